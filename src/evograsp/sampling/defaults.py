"""Sampling defaults that commands show in their ``--help`` (torch-free, so the CLI imports nothing heavy)."""

#: projection steps out of the object (sampling.projection) in ``evograsp grasp``, the demo and the data
#: engine: 30 chosen under protocol v2 on 10 MultiDex *training* objects (bench/bench_guidance.py), then,
#: with the finger reach and over-sampling, 20 (with 3× over-sampling: more grasps that hold in less time
#: than 30 steps with 2×, on procedural and MultiDex training objects, bench/bench_projection.py); the
#: library default stays 0 so that evolution scores exactly the transitions it sampled
DEFAULT_PROJECT_STEPS = 20
#: grasps drawn per grasp kept (``evograsp grasp --oversample``): the kept ones are those whose fingers
#: touch best after the projection (sampling.projection.rank_key); chosen under protocol v2 on
#: procedural and MultiDex *training* objects (bench/bench_projection.py); the library default stays 1
DEFAULT_OVERSAMPLE = 3

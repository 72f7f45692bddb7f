"""Sampling defaults that commands show in their ``--help`` (torch-free, so the CLI imports nothing heavy)."""

#: physics descent steps after guided sampling (``evograsp grasp --refine``): v1's default was 10; under
#: protocol v2 they sink the hand deeper (bench/results/guidance.json), so the command's default is 0
DEFAULT_REFINE_STEPS = 10
#: projection steps out of the object (sampling.projection) in ``evograsp grasp`` and the demo: chosen
#: under protocol v2 on 10 MultiDex *training* objects (bench/bench_guidance.py); the library default
#: stays 0 so that evolution scores exactly the transitions it sampled
DEFAULT_PROJECT_STEPS = 30
#: grasps drawn per grasp kept (``evograsp grasp --oversample``): the kept ones are those whose fingers
#: touch best after the projection (sampling.projection.rank_key); chosen under protocol v2 on
#: procedural and MultiDex *training* objects (bench/bench_projection.py); the library default stays 1
DEFAULT_OVERSAMPLE = 2

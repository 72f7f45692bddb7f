"""Spreading chunks of grasps over workers: in this process, over local processes, or over Ray.

Every grasp is simulated from a full reset, so how grasps are grouped and which worker runs them
does not change any result: serial, process and Ray runs are bit-identical.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

from evograsp.errors import EvograspError, InputError
from evograsp.sim.worker import Chunk, SceneSpec, run_chunk

BACKENDS = ("process", "ray")


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def run_chunks(
    specs: Sequence[SceneSpec],
    chunks: Sequence[Chunk],
    workers: int,
    backend: str = "process",
    on_done: Callable[[int], None] | None = None,
) -> Iterator[tuple]:
    """Yield :func:`~evograsp.sim.worker.run_chunk` results, in completion order."""
    if backend not in BACKENDS:
        raise InputError(f"unknown backend '{backend}' (use one of {', '.join(BACKENDS)})")
    if backend == "ray":
        yield from _ray(specs, chunks, workers, on_done)
    elif workers <= 1 or len(chunks) <= 1:
        for c in chunks:
            res = run_chunk(specs[c.obj], c)
            if on_done:
                on_done(len(c.index))
            yield res
    else:
        yield from _processes(specs, chunks, min(workers, len(chunks)), on_done)


def _processes(specs, chunks, workers, on_done) -> Iterator[tuple]:
    # spawn, not fork: the parent holds torch's thread pools, which a forked child must not inherit.
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        pending = {pool.submit(run_chunk, specs[c.obj], c): len(c.index) for c in chunks}
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                n = pending.pop(f)
                res = f.result()
                if on_done:
                    on_done(n)
                yield res


def _ray(specs, chunks, workers, on_done) -> Iterator[tuple]:
    try:
        import ray
    except ModuleNotFoundError:
        raise EvograspError("the Ray backend needs the optional extra: pip install 'evograsp[ray]'") from None
    started = not ray.is_initialized()
    if started:  # no cluster connected: a private local instance for this evaluation
        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:
        remote = ray.remote(num_cpus=1)(run_chunk)
        refs = [ray.put(s) for s in specs]
        pending = {remote.remote(refs[c.obj], c): len(c.index) for c in chunks}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for r in done:
                n = pending.pop(r)
                res = ray.get(r)
                if on_done:
                    on_done(n)
                yield res
    finally:
        if started:
            ray.shutdown()

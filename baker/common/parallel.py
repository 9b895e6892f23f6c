"""Array work in blocks on every core: numpy releases the GIL inside its loops, so threads
running blocks of one array computation side by side scale on the cores, and small blocks
keep their temporaries in cache (the per-triangle and per-corner stages around the rays:
baker.texels.gbuffer, baker.uvs.plan, baker.meshes.tangents).  Results are the same bits whatever the number
of threads, since each block computes the same values and they are applied in block order.
"""

from __future__ import annotations

import functools
import os

WORKERS = min(os.cpu_count() or 1, 8)      # threads for blocks of array work


def ordered_map(fn, items, workers: int | None = None):
    """fn over items on `workers` threads (default: WORKERS), results yielded in the items'
    order with at most 2 per worker in flight (bounded memory).  One worker: a plain loop."""
    workers = workers or WORKERS
    if workers <= 1:
        yield from map(fn, items)
        return
    from collections import deque
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(workers, thread_name_prefix="vismap-blocks") as pool:
        pending = deque()
        for item in items:
            pending.append(pool.submit(fn, item))
            if len(pending) >= 2 * workers:
                yield pending.popleft().result()
        while pending:
            yield pending.popleft().result()


def in_blocks(fn, count: int, block: int) -> None:
    """fn(start, stop) for the blocks [start, stop) of range(count), on every core; for work
    that writes disjoint slices of preallocated arrays (any order is then the same)."""
    for _ in ordered_map(lambda s: fn(s, min(s + block, count)), range(0, count, block)):
        pass


def one_blas_thread(fn):
    """fn with BLAS kept to one thread: each of the bake's own threads runs small matrix
    products (the bent sums, the transfer's), and OpenBLAS threading them again oversubscribes
    the cores (two threads, face mask 256² × 100 rays: the transfer's cost 1.64× the ray stage
    with OpenBLAS' threads, 1.19× without; docs/quality.md; baker.rays.visibility)."""
    @functools.wraps(fn)
    def one_thread(*args, **kwargs):
        from threadpoolctl import threadpool_limits

        with threadpool_limits(limits=1, user_api="blas"):
            return fn(*args, **kwargs)
    return one_thread

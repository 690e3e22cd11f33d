"""The benches' process pool: a map over jobs, in this process or across workers."""

from __future__ import annotations

import sys
from collections.abc import Iterable
from concurrent.futures import ProcessPoolExecutor
from typing import Any


def pool_map(fn: Any, jobs: list[Any], workers: int, progress: bool = False, desc: str = "") -> list[Any]:
    """``fn`` over ``jobs`` in order: here with one worker, else in that many processes
    (``progress``: a bar on stderr)."""
    if workers <= 1:
        it: Iterable[Any] = map(fn, jobs)
    else:
        ex = ProcessPoolExecutor(max_workers=workers)
        # small chunks: a worker left without one at the end waits for at most one
        it = ex.map(fn, jobs, chunksize=max(1, len(jobs) // (workers * 32)))
    if progress:
        from tqdm import tqdm

        it = tqdm(it, total=len(jobs), desc=desc, file=sys.stderr, leave=False)
    out = list(it)
    if workers > 1:
        ex.shutdown()
    return out

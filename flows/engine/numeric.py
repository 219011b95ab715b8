"""Bit-reproducible stage outputs: the numeric libraries' thread counts are fixed while a stage computes.

A BLAS dot product or matrix product splits its sum across threads, and each thread count adds the
pieces in another order: `x @ x` over two million float64 values gives different last bits with 1, 2
or 4 OpenBLAS threads. Content addressing then sees a new artifact where nothing changed (an upstream
re-run no longer stops at the first equal output). So every stage computes with one BLAS thread,
whatever OMP_NUM_THREADS, OPENBLAS_NUM_THREADS or the machine's load say. OpenMP loops of Open3D and
cKDTree queries are left parallel: each point's result is computed by one thread, never summed across
threads, so their count does not change the bytes.
"""
from __future__ import annotations

import contextlib
import os
from typing import Iterator

# Read by a BLAS library when it is loaded: covers those a stage imports lazily (scipy.linalg, OpenCV).
_BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS",
                          "VECLIB_MAXIMUM_THREADS")
STAGE_BLAS_THREADS = 1


@contextlib.contextmanager
def fixed_numeric_threads() -> Iterator[None]:
    """While a stage computes: every BLAS library already loaded runs STAGE_BLAS_THREADS threads, and one
    loaded meanwhile starts with that many (the variables stay set for later stages of the process)."""
    from threadpoolctl import threadpool_limits

    for name in _BLAS_THREAD_VARIABLES:
        os.environ[name] = str(STAGE_BLAS_THREADS)
    with threadpool_limits(limits=STAGE_BLAS_THREADS, user_api="blas"):
        yield

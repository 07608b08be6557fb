"""One BLAS thread per worker process.

numpy's OpenBLAS starts a thread per core in every process. A pool of one worker per core then
runs cores × cores BLAS threads, which spin against each other on the small matrices of an MPC
step: measured on 2 cores, the certified quadrotor's Monte Carlo on 2 workers ran at 29 ms per
step against 3.8 ms in one process, and at 4.4 ms with one BLAS thread per worker. Each pool's
initializer calls :func:`one_blas_thread` (threadpoolctl sets the loaded libraries' own limits,
which environment variables no longer can once numpy is imported).
"""

from __future__ import annotations

from threadpoolctl import threadpool_limits

__all__ = ["one_blas_thread"]


def one_blas_thread() -> None:
    """Limit this process's BLAS and OpenMP thread pools to one thread each (for the rest of
    its life: the limits are undone only by the returned handle's ``restore``)."""
    threadpool_limits(limits=1)

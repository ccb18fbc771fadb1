"""The engine's run context, shared by every level.

The steps themselves are the modules of :mod:`panto_ros.diagnosis`; a level (today
:mod:`.damper`) supplies its data, baseline forms, candidates and regimes and calls them in
order.  What every level needs from the run is here.
"""
from __future__ import annotations

import contextlib
from typing import Any, Iterator


@contextlib.contextmanager
def single_thread_blas() -> Iterator[Any]:
    """Limit BLAS/LAPACK to one thread while diagnosing (threadpoolctl, when installed).

    The least-squares fits factorise thin Jacobians (a few thousand rows, < 10 columns)
    thousands of times; measured here, one SVD of a 3300 x 7 matrix took 9 ms on one OpenBLAS
    thread and 140-480 ms with the default threads on a loaded 2-core host.
    """
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # optional: without it BLAS keeps its own threading
        yield None
        return
    with threadpool_limits(limits=1, user_api='blas') as lim:
        yield lim

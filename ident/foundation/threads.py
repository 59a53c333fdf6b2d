"""BLAS threads: one thread for the small-matrix work, where more threads only wait for a core.

The project's numerics are small dense matrices (a reduced beam model of 5-40 DOFs, state spaces
of tens of states, LSCF normal equations of a few hundred unknowns): eigenvalue problems, QR,
Lyapunov and Riccati solutions that take microseconds to milliseconds each. OpenBLAS spreads
each call over every core it finds. On an idle machine that gains nothing at these sizes
(``piezo run``: 1.03 x its one-thread time); on a busy one each call waits for threads that the
scheduler runs late, and the same calls become 10-28 times slower (``piezo run`` up to 3.8 x
its one-thread time at load 5-10 on 2 cores, issue 15; ``benchmarks/bench_run.py`` measures it
idle and beside two busy processes). One BLAS thread is then the faster choice, and what the
command line applies.

:func:`blas_threads` limits the BLAS libraries for the code inside a ``with`` block, and
restores them at its end:

- a library already loaded (numpy's and scipy's OpenBLAS are two separate libraries) through
  `threadpoolctl <https://github.com/joblib/threadpoolctl>`_, which sets its thread count and
  puts the previous one back at the end;
- a library loaded inside the block (the command line imports numpy and scipy only when a
  command runs), and any child process started inside it (a Dask worker), through the BLAS
  environment variables of :data:`BLAS_ENV_VARS`, which a library reads once, when it is
  loaded. Such a library keeps the limit after the block: it has no earlier count to go back to.

:func:`cli_blas_threads` is the command line's choice: the environment variable
``PIEZO_BLAS_THREADS`` (:data:`BLAS_THREADS_ENV`) if set (``N``: N threads; ``0``: leave the
libraries their own default), else the library's own variable if the user set one
(``OPENBLAS_NUM_THREADS``, ``MKL_NUM_THREADS``, ``BLIS_NUM_THREADS``, ``OMP_NUM_THREADS``),
else one thread.

Examples
--------
>>> import numpy as np
>>> from threadpoolctl import threadpool_info
>>> from ident.foundation.threads import blas_threads
>>> with blas_threads(1):
...     {lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"}
{1}
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator, Mapping

from ident.foundation.errors import InputError

__all__ = ["BLAS_ENV_VARS", "BLAS_THREADS_ENV", "blas_threads", "cli_blas_threads"]

BLAS_THREADS_ENV = "PIEZO_BLAS_THREADS"

# the thread-count variables the BLAS libraries read when they are loaded (OpenBLAS, MKL, BLIS)
BLAS_ENV_VARS = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS")

# the modules through which the project's BLAS libraries are loaded (numpy's and scipy's
# OpenBLAS): while neither is imported, no BLAS library is loaded
_BLAS_CARRIERS = ("numpy", "scipy")

# the user's own choice of threads, which the command line leaves alone (OpenBLAS and MKL also
# read OMP_NUM_THREADS when their own variable is not set)
_USER_VARS = (*BLAS_ENV_VARS, "OMP_NUM_THREADS")


def cli_blas_threads(environ: Mapping[str, str] | None = None) -> int | None:
    """The number of BLAS threads the command line runs with; None: the libraries' default.

    Parameters
    ----------
    environ : mapping, optional
        The environment (default ``os.environ``).

    Returns
    -------
    int or None
        ``PIEZO_BLAS_THREADS`` if set (``0``: None); else None if one of ``OPENBLAS_NUM_THREADS``,
        ``MKL_NUM_THREADS``, ``BLIS_NUM_THREADS``, ``OMP_NUM_THREADS`` is set (the user chose);
        else 1.

    Raises
    ------
    InputError
        ``PIEZO_BLAS_THREADS`` is not a whole number >= 0; the message quotes it.

    Examples
    --------
    >>> cli_blas_threads({})
    1
    >>> cli_blas_threads({"PIEZO_BLAS_THREADS": "0"}) is None
    True
    >>> cli_blas_threads({"OPENBLAS_NUM_THREADS": "4"}) is None
    True
    """
    env = os.environ if environ is None else environ
    text = env.get(BLAS_THREADS_ENV)
    if text is None:
        return None if any(env.get(name) for name in _USER_VARS) else 1
    try:
        n = int(text.strip())
    except ValueError:
        n = -1
    if n < 0:
        raise InputError(f"environment variable {BLAS_THREADS_ENV}: expected a whole number of "
                         f"BLAS threads (1, 2, ...; 0 for the BLAS library's default), got "
                         f"{text!r}")
    return n or None


@contextlib.contextmanager
def blas_threads(limit: int | None) -> Iterator[None]:
    """At most ``limit`` BLAS threads for the code inside the ``with`` block.

    Parameters
    ----------
    limit : int or None
        Threads per BLAS library, >= 1; None leaves the libraries as they are (a no-op).

    Notes
    -----
    The BLAS libraries loaded on entry are set to ``limit`` threads (threadpoolctl) and set
    back on exit; with neither numpy nor scipy imported, none is loaded, and threadpoolctl is
    not imported. The variables :data:`BLAS_ENV_VARS` are ``limit`` inside the block and
    restored on exit: a BLAS library loaded inside the block, and a process started inside it,
    start with ``limit`` threads and keep them. The thread count of a BLAS library is a
    setting of the whole process: do not enter this from several threads with different
    limits.

    Raises
    ------
    InputError
        ``limit`` is not None or a whole number >= 1.
    """
    if limit is None:
        yield
        return
    if isinstance(limit, bool) or not isinstance(limit, int) or limit < 1:
        raise InputError(f"limit: expected None or a whole number of BLAS threads >= 1, got "
                         f"{limit!r}")
    saved = {name: os.environ.get(name) for name in BLAS_ENV_VARS}
    os.environ.update(dict.fromkeys(BLAS_ENV_VARS, str(limit)))
    try:
        if not any(name in sys.modules for name in _BLAS_CARRIERS):
            # nothing loaded yet to limit (the command line, before a command imports numpy):
            # the variables are enough, and threadpoolctl's import (17 ms) is saved
            yield
            return
        from threadpoolctl import threadpool_limits  # type: ignore[import-untyped]

        with threadpool_limits(limits=limit, user_api="blas"):
            yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value

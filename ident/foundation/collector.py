"""The cyclic garbage collector around start-up imports, and in forked workers.

Importing numpy, scipy, pandas and matplotlib creates a few hundred thousand objects and almost
no garbage, yet CPython's collector, triggered by the allocations, walks the growing heap again
and again while they load: 0.05 s of the 0.5 s that ``piezo run`` spends importing (issue 15).
Such a block runs with the collector off (:func:`imports_uncollected`, or
:func:`pause_collection` then :func:`freeze_and_resume`), and what it built is then frozen
(:func:`gc.freeze`): later collections skip those long-lived objects. A forked worker freezes
what it inherited the same way: the collections triggered by the garbage of the figures it
draws (a matplotlib figure is a web of cycles, collected while the next one is drawn) took
0.07 s of the drawing of ``piezo run``'s four figures, and it no longer writes to the pages it
shares with its parent just to update their collector counts.

Nothing is freed that would have lived: the objects frozen stay alive as they would have
(imported modules live until the interpreter ends). The cost is that cyclic garbage made while
the collector is off, if any, is kept until the process ends.
"""

from __future__ import annotations

import contextlib
import gc
from collections.abc import Iterator

__all__ = ["freeze_and_resume", "imports_uncollected", "pause_collection"]


def pause_collection() -> bool:
    """Turn the cyclic garbage collector off; returns whether it was on."""
    was_enabled = gc.isenabled()
    gc.disable()
    return was_enabled


def freeze_and_resume(enable: bool = True) -> None:
    """Freeze every object now tracked (:func:`gc.freeze`: no later collection visits them),
    then, with ``enable``, turn the collector on."""
    gc.freeze()
    if enable:
        gc.enable()


@contextlib.contextmanager
def imports_uncollected() -> Iterator[None]:
    """No cyclic garbage collection in the block; on leaving it, every object then tracked is
    frozen and the collector is on again if it was.

    For a block that imports modules or builds other long-lived state, not for computations
    that make garbage: cyclic garbage made in the block is never collected.

    Examples
    --------
    >>> import gc
    >>> with imports_uncollected():
    ...     import json
    >>> gc.isenabled()
    True
    """
    was_enabled = pause_collection()
    try:
        yield
    finally:
        freeze_and_resume(was_enabled)

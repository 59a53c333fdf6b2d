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

What freezing costs: every object the collector tracks at that moment is out of its reach for
good (:func:`gc.unfreeze` undoes it). The live objects stay alive as they would have, but
cyclic garbage not yet collected then, made in the block or before it, is never freed. Hence
for blocks that import or build long-lived state only, and :func:`imports_uncollected`
freezes only when its block imported a module.
"""

from __future__ import annotations

import contextlib
import gc
import sys
from collections.abc import Iterator

__all__ = ["freeze_and_resume", "imports_uncollected", "pause_collection"]


def pause_collection() -> bool:
    """Turn the cyclic garbage collector off; returns whether it was on."""
    was_enabled = gc.isenabled()
    gc.disable()
    return was_enabled


def freeze_and_resume(*, enable: bool = True) -> None:
    """Freeze every object now tracked (:func:`gc.freeze`: no later collection visits them);
    then, with ``enable``, turn the collector on (``enable=False``: leave it as it is)."""
    gc.freeze()
    if enable:
        gc.enable()


@contextlib.contextmanager
def imports_uncollected() -> Iterator[None]:
    """No cyclic garbage collection in the block; on leaving it, if the block imported a
    module, every object then tracked is frozen; the collector is on again if it was.

    For a block that imports modules (a command's imports), not for computations that make
    garbage: cyclic garbage made in the block is never collected. A block that imports
    nothing new (the modules were loaded by an earlier call in the same process) freezes
    nothing, so that repeated calls (tests, a notebook) do not keep their garbage.

    Examples
    --------
    >>> import gc
    >>> with imports_uncollected():
    ...     import json
    >>> gc.isenabled()
    True
    """
    was_enabled = pause_collection()
    modules = len(sys.modules)
    try:
        yield
    finally:
        if len(sys.modules) > modules:
            gc.freeze()
        if was_enabled:
            gc.enable()

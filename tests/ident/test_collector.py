"""ident.foundation.collector: the collector off in the block, what it built frozen, the
collector's state restored (also after an error)."""

from __future__ import annotations

import gc
import itertools

import pytest

from ident.foundation.collector import freeze_and_resume, imports_uncollected, pause_collection


@pytest.fixture(autouse=True)
def _collector_as_found():
    """Each test leaves the test process' collector as it found it, nothing frozen."""
    was_enabled = gc.isenabled()
    yield
    gc.unfreeze()
    if was_enabled:
        gc.enable()
    else:
        gc.disable()


def test_the_block_runs_uncollected_and_what_it_built_is_frozen():
    gc.enable()
    gc.unfreeze()
    with imports_uncollected():
        assert not gc.isenabled()
        built = [[] for _ in range(1000)]  # tracked containers, as a module's import makes
        for a, b in itertools.pairwise(built):
            a.append(b)  # and cycles among some of them
        built[-1].append(built[0])
    assert gc.isenabled()
    assert gc.get_freeze_count() >= len(built)
    collectable = {id(x) for x in gc.get_objects()}  # the frozen ones are not among them
    assert not any(id(x) in collectable for x in built)


def test_a_collector_that_was_off_stays_off_and_an_error_still_restores():
    gc.disable()
    with imports_uncollected():
        pass
    assert not gc.isenabled()
    gc.enable()
    with pytest.raises(ZeroDivisionError):
        with imports_uncollected():
            1 / 0  # noqa: B018
    assert gc.isenabled()


def test_pause_then_freeze_and_resume():
    gc.enable()
    assert pause_collection() is True
    assert not gc.isenabled()
    assert pause_collection() is False  # already off
    freeze_and_resume(enable=False)
    assert not gc.isenabled()
    freeze_and_resume()
    assert gc.isenabled()

"""ident.foundation.collector: the collector off in the block, what it built frozen, the
collector's state restored (also after an error)."""

from __future__ import annotations

import gc
import itertools
import sys
import types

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


def _build(name: str) -> list[list]:
    """Tracked containers with cycles among them, as a module's import makes, and a module
    (a new entry of sys.modules)."""
    built: list[list] = [[] for _ in range(1000)]
    for a, b in itertools.pairwise(built):
        a.append(b)
    built[-1].append(built[0])
    sys.modules[name] = types.ModuleType(name)
    return built


def test_the_block_runs_uncollected_and_what_it_built_is_frozen():
    gc.enable()
    gc.unfreeze()
    try:
        with imports_uncollected():
            assert not gc.isenabled()
            built = _build("_piezo_test_module")
    finally:
        del sys.modules["_piezo_test_module"]
    assert gc.isenabled()
    assert gc.get_freeze_count() >= len(built)
    collectable = {id(x) for x in gc.get_objects()}  # the frozen ones are not among them
    assert not any(id(x) in collectable for x in built)


def test_a_block_that_imports_nothing_freezes_nothing():
    """A second call in the same process (the modules loaded already) keeps no garbage."""
    gc.enable()
    gc.unfreeze()
    with imports_uncollected():
        built = [[] for _ in range(1000)]
    assert gc.get_freeze_count() == 0
    collectable = {id(x) for x in gc.get_objects()}
    assert all(id(x) in collectable for x in built[:10])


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

"""Figures drawn in worker processes (FigureDrawer, piezo run): the same bytes as drawn in the
process itself, errors raised again as themselves, no worker outliving its drawer."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
import warnings
from concurrent.futures import CancelledError
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from design.studies.cases import parse_design
from design.studies.study import STUDY_FIGURES, design_study, study_figures
from design.studies.workflow import _figure_study
from ident import StructuralModel
from ident.foundation.errors import InputError
from ident.foundation.figures import FigureDrawer, axes, figure_png, figure_processes

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def inputs():
    """Two lightly damped rotations, two cases and a trade-off; time histories of 50,001
    samples, long enough that the figures draw envelopes and the drawer shares the arrays
    through memory (more than a megabyte)."""
    M = np.diag([1.0, 2.0])
    K = np.array([[300.0, -100.0], [-100.0, 200.0]])
    model = StructuralModel(M=M, C=1e-3 * K, K=K, K_s=[[1.0, -1.0]], K_D=[[-1.0], [1.0]],
                            recovery=[[0.5, 1.0]], recovery_labels=("tip",),
                            provenance={"producer": "test"})
    design = parse_design({
        "version": 1, "duration": 0.5, "tradeoff": {"case": "energy", "voltage_limit": 1e-3},
        "cases": [{"name": "energy", "Q": "identity"},
                  {"name": "limited", "Q": "identity", "at_voltage_limit": True}]})
    return model, design


@pytest.fixture(scope="module")
def study(inputs):
    model, design = inputs
    return design_study(model, design, dt=1e-5)


@pytest.fixture(scope="module")
def serial_pngs(study):
    return {name: figure_png(fig) for name, fig in study_figures(study).items()}


def _bad_figure(n):
    raise InputError(f"figure {n}: no data")


def _draw_in(drawer, study):
    for name, make in STUDY_FIGURES.items():
        drawer.submit(name, make, _figure_study(study, name))
    return drawer.results()


@pytest.mark.parametrize(("processes", "preload"), [
    (0, None), (1, None), (2, None), (2, ("design.studies.study",))])
def test_drawn_in_workers_or_here_the_same_bytes(study, serial_pngs, processes, preload):
    """Each figure, drawn from the study as a worker receives it (the time histories cut to
    what the figure draws, large arrays through shared memory), is the same PNG file as
    study_figures + figure_png of the whole study in this process."""
    assert study.responses["energy"].t.size == 50_001
    with FigureDrawer(processes=processes, preload=preload) as drawer:
        pngs = _draw_in(drawer, study)
        if preload is not None:  # forked from the fork server, which warmed up and preloaded
            assert drawer.preload == preload
            assert all(proc.pid is not None for proc, _ in drawer._workers)
    assert list(pngs) == list(serial_pngs)
    for name, png in pngs.items():
        assert png == serial_pngs[name], name


def test_a_worker_error_is_raised_again_and_the_workers_end():
    with FigureDrawer(processes=2) as drawer:
        procs = [proc for proc, _ in drawer._workers]
        drawer.submit("fine", axes, None)
        drawer.submit("bad", _bad_figure, 3)
        with pytest.raises(InputError, match="figure 3: no data"):
            drawer.results()
    assert not any(proc.is_alive() for proc in procs)


def test_what_does_not_pickle_raises_at_submit():
    with FigureDrawer(processes=1) as drawer, pytest.raises(Exception, match="pickle"):
        drawer.submit("lambda", lambda: None)


def test_an_exception_in_the_block_ends_the_workers():
    with pytest.raises(RuntimeError, match="numerics failed"):
        with FigureDrawer(processes=2) as drawer:
            procs = [proc for proc, _ in drawer._workers]
            drawer.submit("empty", axes, None)
            raise RuntimeError("numerics failed")
    assert not any(proc.is_alive() for proc in procs)


@pytest.mark.parametrize("preload", [None, ()], ids=["forked here", "fork server"])
def test_a_killed_worker_leaves_its_figures_to_this_process(study, serial_pngs, preload):
    with FigureDrawer(processes=1, preload=preload) as drawer:
        drawer._started.wait(timeout=60)  # (set at once without preload)
        proc = drawer._workers[0][0]
        os.kill(proc.pid, signal.SIGKILL)
        proc.join()
        pngs = _draw_in(drawer, study)
    assert pngs == serial_pngs


def _sleep_unless_in(pid, seconds):
    """The pid it runs in; sleeps ``seconds`` first unless that is ``pid``."""
    if os.getpid() != pid:
        time.sleep(seconds)
    return os.getpid()


def _bad_call(n):
    raise InputError(f"call {n}: bad input")


def _a_closure():
    return lambda: None


@pytest.mark.parametrize(("processes", "preload"), [
    (0, None), (1, None), (2, ("design.studies.study",))])
def test_the_sweep_in_a_worker_is_the_one_computed_here(inputs, study, processes, preload):
    """design_study(executor=drawer.executor) runs the trade-off in a worker beside the
    cases: every array of it is the same, bit for bit, as the sweep run in this process (the
    worker has the caller's BLAS and the same inputs), and so is everything the study
    reports."""
    model, design = inputs
    with FigureDrawer(processes=processes, preload=preload) as drawer:
        where = drawer.call(os.getpid).result()
        remote = design_study(model, design, dt=1e-5, executor=drawer.executor)
    assert (where == os.getpid()) == (processes == 0)
    for f in fields(study.tradeoff):
        a, b = getattr(study.tradeoff, f.name), getattr(remote.tradeoff, f.name)
        if isinstance(a, np.ndarray):
            assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True), f.name
        else:
            assert a == b, f.name
    assert remote.limits.equals(study.limits) and remote.damping.equals(study.damping)
    assert remote.record == study.record


def _collector_state():
    import gc
    return gc.isenabled(), gc.get_freeze_count()


@pytest.mark.parametrize("preload", [None, ("json",)], ids=["forked here", "fork server"])
def test_a_worker_collects_garbage_and_has_frozen_what_it_inherited(preload):
    """A worker freezes what it inherited (ident.foundation.collector) and collects its own
    garbage: with the collector off a long sweep in it would keep all its cycles. This
    process is made to fork with its collector off and nothing frozen, so that a worker that
    did neither would fail (another test's piezo run may have frozen this process)."""
    import gc

    was_enabled = gc.isenabled()
    gc.unfreeze()
    gc.disable()
    try:
        with FigureDrawer(processes=1, preload=preload) as drawer:
            enabled, frozen = drawer.call(_collector_state).result()
    finally:
        if was_enabled:
            gc.enable()
    assert enabled
    assert frozen > 10_000  # matplotlib and numpy alone leave more than that


def test_a_call_raises_its_error_and_the_drawer_goes_on():
    with FigureDrawer(processes=1) as drawer:
        failed = drawer.call(_bad_call, 2)
        with pytest.raises(InputError, match="call 2: bad input"):
            failed.result()
        assert isinstance(failed.exception(), InputError)
        unpicklable = drawer.call(_a_closure)  # the value, not the call, fails to pickle
        with pytest.raises(Exception, match=r"pickle|local object"):
            unpicklable.result()
        drawer.submit("fine", axes, None)
        assert drawer.results()["fine"][:4] == b"\x89PNG"


def test_a_call_of_a_killed_worker_runs_here():
    with FigureDrawer(processes=1) as drawer:
        call = drawer.call(_sleep_unless_in, os.getpid(), 60)
        proc = drawer._workers[0][0]
        os.kill(proc.pid, signal.SIGKILL)
        t = time.monotonic()
        assert call.result() == os.getpid()  # not the worker's after 60 s
    assert time.monotonic() - t < 30


def test_an_unanswered_call_is_cancelled_when_the_drawer_closes():
    with pytest.raises(RuntimeError, match="numerics failed"):
        with FigureDrawer(processes=1) as drawer:
            call = drawer.call(_sleep_unless_in, os.getpid(), 60)
            with pytest.raises(TimeoutError):
                call.result(timeout=0.2)
            raise RuntimeError("numerics failed")
    assert call.cancelled()
    with pytest.raises(CancelledError):
        call.result()


def test_figures_go_to_the_worker_without_a_call():
    """A task goes to the worker with the fewest unanswered tasks and, of those, the fewest
    calls: while one worker runs the sweep, the other takes the figures."""
    with FigureDrawer(processes=2) as drawer:
        call = drawer.call(_sleep_unless_in, os.getpid(), 0.5)
        drawer.submit("a", axes, None)
        drawer.submit("b", axes, None)
        busy = next(job.worker for job in drawer._pending.values() if job.future is call)
        assert {drawer._pending[name].worker for name in "ab"} == {1 - busy}
        assert call.result() != os.getpid()
        assert set(drawer.results()) == {"a", "b"}


_EARLY_EXCEPTION = r"""
import json, sys, time
from ident.foundation.figures import FigureDrawer, axes
if __name__ == "__main__":
    try:
        with FigureDrawer(processes=2, preload=("design.studies.study",)) as drawer:
            drawer.submit("empty", axes, None)
            raise RuntimeError("early")
    except RuntimeError:
        pass
    starting = drawer._starter.is_alive()  # the server still importing: not waited for
    closed = all(proc is None for proc, _ in drawer._workers)
    drawer._starter.join()
    print(json.dumps({"starting": starting, "closed": closed}))
"""


def test_an_exception_before_the_fork_server_is_ready_ends_the_drawer_at_once():
    """Ctrl-C or an error right after the drawer is made: close(terminate=True) does not wait
    for the fork server's imports; a worker started afterwards finds its pipe closed and
    ends. In a fresh interpreter, whose fork server has yet to import matplotlib and the
    study's modules (a second or so), the block is left while the starter still waits."""
    import json

    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))}
    proc = subprocess.run([sys.executable, "-c", _EARLY_EXCEPTION], capture_output=True,
                          text=True, env=env, check=True, timeout=120)
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == {"starting": True,
                                                                "closed": True}


def test_preload_is_a_sequence_of_names():
    with pytest.raises(InputError, match=re.escape(
            "preload must be a sequence of module names, got the string 'design.studies.study'")):
        FigureDrawer(processes=1, preload="design.studies.study")


def test_figure_processes_from_the_environment():
    assert figure_processes({"PIEZO_FIGURE_PROCESSES": "0"}) == 0
    assert figure_processes({"PIEZO_FIGURE_PROCESSES": "3"}) == 3
    assert figure_processes({}, default=2) in (0, 2)  # 0 on one CPU
    for bad in ("-1", "two", "1.5"):
        with pytest.raises(InputError, match=f"PIEZO_FIGURE_PROCESSES must be a whole number "
                                             f">= 0 .*got '{bad}'"):
            figure_processes({"PIEZO_FIGURE_PROCESSES": bad})


def test_piezo_run_bad_figure_processes_is_one_line(tmp_path):
    out = tmp_path / "out"
    env = {**os.environ, "PIEZO_FIGURE_PROCESSES": "many",
           "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))}
    proc = subprocess.run(
        [sys.executable, "-m", "design", "run", str(REPO / "data/recording/paper_beam_test.mcap"),
         "--beam", str(REPO / "data/beam/paper_beam.toml"), "--fmin", "10", "--fmax", "3900",
         "--out", str(out)], capture_output=True, text=True, env=env, check=False)
    assert proc.returncode == 2
    assert proc.stderr == ("piezo: error: PIEZO_FIGURE_PROCESSES must be a whole number >= 0 "
                           "(0: draw the figures in the process itself), got 'many'\n")
    assert not out.exists()


@pytest.mark.slow
def test_piezo_run_in_workers_and_here_writes_the_same_files(tmp_path):
    """piezo run on the shipped data: every file the same, drawn in two workers or in the
    process itself (the figures' bytes, and the tables and reports that do not depend on
    where the figures were drawn)."""
    outs = {}
    for processes in ("2", "0"):
        outs[processes] = tmp_path / f"out{processes}"
        env = {**os.environ, "PIEZO_FIGURE_PROCESSES": processes, "PYTHONPATH": os.pathsep.join(
            filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))}
        subprocess.run(
            [sys.executable, "-m", "design", "run",
             str(REPO / "data/recording/paper_beam_test.mcap"), "--beam",
             str(REPO / "data/beam/paper_beam.toml"), "--fmin", "10", "--fmax", "3900",
             "--out", str(outs[processes])], capture_output=True, env=env, check=True)
    names = sorted(p.name for p in outs["2"].iterdir())
    assert names == sorted(p.name for p in outs["0"].iterdir())
    assert {"tip_velocity.png", "actuator_inputs.png", "damping.png", "tradeoff.png"} <= set(names)
    for name in names:
        assert (outs["2"] / name).read_bytes() == (outs["0"] / name).read_bytes(), name


def _draw_in_a_daemon(_):
    with FigureDrawer(processes=2) as drawer:
        drawer.submit("empty", axes, None)
        return drawer.results()["empty"], len(drawer._workers)


def test_a_daemonic_process_draws_here():
    """A daemonic process (a multiprocessing pool's worker) may start no processes of its own:
    the drawer draws in it instead."""
    import multiprocessing

    with multiprocessing.get_context("fork").Pool(1) as pool:
        [(png, workers)] = pool.map(_draw_in_a_daemon, [0])
    assert workers == 0
    assert png == figure_png(axes(None))


def test_ctrl_c_during_piezo_run_leaves_no_process(tmp_path):
    """Ctrl-C (SIGINT to the whole process group, as a terminal sends it) while the figure
    workers are running: exit 130 with one line, and no process of the group is left."""
    import time

    env = {**os.environ, "PIEZO_FIGURE_PROCESSES": "2", "PYTHONPATH": os.pathsep.join(
        filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))}
    proc = subprocess.Popen(
        [sys.executable, "-m", "design", "run", str(REPO / "data/recording/paper_beam_test.mcap"),
         "--beam", str(REPO / "data/beam/paper_beam.toml"), "--fmin", "10", "--fmax", "3900",
         "--out", str(tmp_path / "out")], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, env=env, start_new_session=True)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:  # until both figure workers exist (forked by the fork
        # server, a child of the command: the command, its server, the resource tracker, two
        # workers)
        group = _session(proc.pid)
        if len(group) >= 5:
            break
        time.sleep(0.05)
    else:
        pytest.fail(f"piezo run started no figure workers: {sorted(group)}")
    os.killpg(proc.pid, signal.SIGINT)
    _, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 130, stderr
    assert stderr.strip().splitlines()[-1] == "piezo: interrupted"
    deadline = time.monotonic() + 5
    while _session(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _session(proc.pid)  # every process of the command gone, none orphaned
    assert not (tmp_path / "out").exists()


def _session(sid: int) -> set[int]:
    """The live (not zombie) processes of session ``sid``."""
    found = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) == sid and fields[0] != "Z":  # state, ppid, pgrp, session
            found.add(int(stat.parent.name))
    return found


def test_a_figure_error_met_while_waiting_for_a_call_is_raised_there():
    """Waiting for a call reads every answer: a figure's error that arrives meanwhile is raised
    (as results() would raise it), the drawer closed and the call cancelled."""
    with FigureDrawer(processes=1) as drawer:
        procs = [proc for proc, _ in drawer._workers]
        drawer.submit("bad", _bad_figure, 5)
        call = drawer.call(_sleep_unless_in, os.getpid(), 0.2)
        with pytest.raises(InputError, match="figure 5: no data"):
            call.result()
        assert call.cancelled()
    assert not any(proc.is_alive() for proc in procs)


def _warns_and_returns(text, value):
    warnings.warn(text, RuntimeWarning, stacklevel=1)
    return value


def _warning_figure(text):
    warnings.warn(text, UserWarning, stacklevel=1)
    return axes(None)


def test_a_task_s_warnings_are_issued_here_under_this_process_filters():
    """A warning given in a worker comes back with the answer and is issued here: seen by
    warnings filters and pytest.warns, and raised where the filter says "error", as if the
    task had run here."""
    with FigureDrawer(processes=1) as drawer:
        call = drawer.call(_warns_and_returns, "overflow in the sweep", 3)
        with pytest.warns(RuntimeWarning, match="overflow in the sweep"):
            assert call.result() == 3
        drawer.submit("warned", _warning_figure, "a glyph is missing")
        with pytest.warns(UserWarning, match="a glyph is missing"):
            drawer.results()
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            strict = drawer.call(_warns_and_returns, "overflow again", 4)
            with pytest.raises(RuntimeWarning, match="overflow again"):
                strict.result()


def test_closing_with_a_call_still_running_does_not_wait_for_it():
    with FigureDrawer(processes=1) as drawer:
        proc = drawer._workers[0][0]
        call = drawer.call(_sleep_unless_in, os.getpid(), 60)
        time.sleep(0.3)  # the worker has it
        t = time.monotonic()
    assert time.monotonic() - t < 3.0  # not the 5 s join, nor the 60 s call
    assert call.cancelled() and not proc.is_alive()

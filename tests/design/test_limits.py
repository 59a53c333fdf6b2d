"""Actuator limits: peak and rms against closed forms, the paper's G(a) within 100 V rms, and the
R scaling that makes a design meet a limit (and is the smallest that does)."""

from __future__ import annotations

import numpy as np
import pytest

from design.analysis.simulation import TimeResponse, initial_response, pluck_state
from design.compensators.limits import (
    AMPLIFIER_RMS_LIMIT,
    actuator_limits,
    limit_table,
    scale_R_for_limits,
)
from design.solvers.output_feedback import optimal_output_feedback
from design.studies.paper import load_paper_example
from ident import build_model, load_description

EX = load_paper_example()


def _sine_response(amplitude: float, f: float, periods: int, per_period: int) -> TimeResponse:
    t = np.arange(periods * per_period) / (f * per_period)
    u = np.column_stack([amplitude * np.sin(2 * np.pi * f * t),
                         0.5 * amplitude * np.cos(2 * np.pi * f * t)])
    z = np.zeros((t.size, 0))
    return TimeResponse(t=t, x=z, y=z, u=u, z=z, z_labels=(), x0=np.zeros(0))


def test_sine_closed_forms():
    # whole periods, uniform samples (a multiple of 4 per period hits the peaks):
    # mean of sin^2 is exactly 1/2, so rms = a / sqrt(2) to round-off
    resp = _sine_response(150.0, 50.0, periods=10, per_period=64)
    chk = actuator_limits(resp, limit_rms=100.0, limit_peak=200.0)
    assert chk.u_peak == pytest.approx([150.0, 75.0], rel=1e-12)
    assert chk.u_rms == pytest.approx([150.0 / np.sqrt(2), 75.0 / np.sqrt(2)], rel=1e-12)
    assert chk.rms_ratio[0] == pytest.approx(150.0 / np.sqrt(2) / 100.0, rel=1e-12)
    assert chk.within is False and chk.worst == pytest.approx(chk.rms_ratio[0])
    # a moving window of one period gives the same rms everywhere
    win = actuator_limits(resp, limit_rms=100.0, rms_window=1 / 50.0)
    assert win.u_rms == pytest.approx(chk.u_rms, rel=1e-12)
    table = limit_table(chk)
    assert list(table["within limit"]) == [False, True]
    assert list(table.columns) == ["actuator", "u peak [V]", "u rms [V]", "limit rms [V]",
                                   "limit peak [V]", "rms / limit [-]", "peak / limit [-]",
                                   "within limit"]


def test_moving_rms_sees_a_burst_the_record_rms_dilutes():
    resp = _sine_response(100.0, 50.0, periods=40, per_period=64)
    u = resp.u.copy()
    u[64 * 4:] = 0.0  # 4 periods on, 36 off
    resp = TimeResponse(t=resp.t, x=resp.x, y=resp.y, u=u, z=resp.z, z_labels=(), x0=resp.x0)
    whole = actuator_limits(resp, limit_rms=AMPLIFIER_RMS_LIMIT)
    moving = actuator_limits(resp, limit_rms=AMPLIFIER_RMS_LIMIT, rms_window=2 / 50.0)
    assert whole.u_rms[0] == pytest.approx(100 / np.sqrt(2) * np.sqrt(4 / 40), rel=1e-12)
    assert moving.u_rms[0] == pytest.approx(100 / np.sqrt(2), rel=1e-12)


@pytest.fixture(scope="module")
def pluck(data_dir):
    beam = build_model(load_description(data_dir / "beam" / "paper_beam.toml"))
    return pluck_state(beam, deflection=1e-3)


def test_paper_G_a_is_far_within_the_amplifier_limit(pluck):
    resp = initial_response(EX.A, EX.B, EX.C, EX.table4["a"], pluck, duration=0.25, dt=1e-5)
    chk = actuator_limits(resp, rms_window=0.01)
    # a 1 mm tip pluck needs about a volt: two orders of magnitude below 100 V rms
    assert chk.within and chk.worst < 0.01


def test_scaling_R_meets_a_limit_and_is_the_smallest(pluck):
    limit = 0.1  # V rms: a small amplifier, so that the 1 mm pluck exceeds it
    kwargs = {"duration": 0.25, "dt": 1e-5, "rms_window": 0.01, "limit_rms": limit}
    out = scale_R_for_limits(EX.A, EX.B, EX.C, EX.Q["a"], EX.R, EX.X0, pluck, rtol=0.01,
                             **kwargs)
    assert out.history[0][0] == 1.0 and out.history[0][1] > 1.0  # unscaled violates
    assert out.R_scale > 1 and out.check.within
    assert np.allclose(out.R, out.R_scale * EX.R)
    assert out.design.converged
    # the check is reproduced by an independent design and simulation at that R
    res = optimal_output_feedback(EX.A, EX.B, EX.C, EX.Q["a"], out.R, EX.X0)
    resp = initial_response(EX.A, EX.B, EX.C, res.G, pluck, duration=0.25, dt=1e-5)
    assert actuator_limits(resp, rms_window=0.01, limit_rms=limit).within
    # ... and 1 % less weight (the bisection's resolution) does not meet it
    res = optimal_output_feedback(EX.A, EX.B, EX.C, EX.Q["a"], out.R / 1.011, EX.X0)
    resp = initial_response(EX.A, EX.B, EX.C, res.G, pluck, duration=0.25, dt=1e-5)
    assert not actuator_limits(resp, rms_window=0.01, limit_rms=limit).within


def test_already_within_is_not_scaled(pluck):
    out = scale_R_for_limits(EX.A, EX.B, EX.C, EX.Q["a"], EX.R, EX.X0, pluck, duration=0.05,
                             dt=1e-5)
    assert out.R_scale == 1.0 and len(out.history) == 1


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"limit_rms": -1.0}, "limit_rms must be a positive number"),
        ({"limit_peak": 0.0}, "limit_peak must be a positive number"),
        ({"rms_window": 10.0}, "rms_window 10.0 s is longer than the record"),
    ],
)
def test_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        actuator_limits(_sine_response(1.0, 50.0, 2, 8), **kwargs)


def test_voltage_figure():
    from design.studies.sweep_plots import plot_actuator_voltage

    resp = _sine_response(150.0, 50.0, periods=2, per_period=16)
    chk = actuator_limits(resp, limit_rms=100.0, limit_peak=200.0)
    lines = plot_actuator_voltage(resp, chk, channel=0)
    assert len(lines) == 5  # voltage, +-rms limit, +-peak limit
    assert np.array_equal(lines[0].get_ydata(), resp.u[:, 0])
    assert lines[1].get_ydata()[0] == pytest.approx(100.0 * np.sqrt(2))

"""LQG compensators: Riccati closed forms and residuals, the full-state (LQR) limit, separation,
the discrete filter (filterpy) against scipy's discrete Riccati solution, the sampled-data limit,
and the paper's model against the static G(a)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from design.analysis.damping import lqg_damping_table
from design.analysis.mode_matching import match_modes
from design.analysis.simulation import compensator_response
from design.compensators.compensator import Compensator, closed_loop
from design.compensators.kalman import run_kalman_filter
from design.compensators.lqg import lqg, lqg_discrete
from design.solvers.balancing import balancing_scale
from design.solvers.discretization import discrete_noise, zoh
from design.solvers.output_feedback import output_feedback_cost
from design.solvers.riccati import continuous_riccati
from design.studies.paper import load_paper_example

EX = load_paper_example()
A, B, C = EX.A, EX.B, EX.C
QA, R = EX.Q["a"], EX.R
GA = EX.table4["a"]
# process noise on the rates (forces on the structure), a low sensor noise (V^2 s)
W_RATES = np.diag([0.0] * 5 + [1.0] * 5)
V_LOW = 1e-6 * np.eye(2)


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


# ------------------------------------------------------------------------------ Riccati
def test_lqr_double_integrator_closed_form():
    # x'' = u, Q = I, R = 1: P = [[sqrt3, 1], [1, sqrt3]], K = [1, sqrt3] (Anderson & Moore ex.)
    Ai = np.array([[0.0, 1.0], [0.0, 0.0]])
    Bi = np.array([[0.0], [1.0]])
    sol = continuous_riccati(Ai, Bi, np.eye(2), np.eye(1))
    s3 = np.sqrt(3.0)
    # 1e-12: a 2 x 2 Riccati equation is solved to machine precision times a small factor
    assert np.allclose(sol.P, [[s3, 1.0], [1.0, s3]], rtol=0, atol=1e-12)
    assert np.allclose(sol.gain, [[1.0, s3]], rtol=0, atol=1e-12)
    assert sol.residual < 1e-14


def test_paper_riccati_residuals_and_lower_bound():
    d = lqg(A, B, C, QA, R, W=W_RATES, V=V_LOW)
    # solved in balanced coordinates: residuals near round-off of entries up to 1e8
    assert d.regulator.residual < 1e-11
    assert d.estimator.residual < 1e-9
    assert np.allclose(d.P, d.P.T, rtol=1e-12) and np.min(np.linalg.eigvalsh(d.P)) > -1e-12 * \
        np.max(np.abs(d.P))
    # state feedback is a superset of output feedback: tr(P X0) <= J(G) for every stabilizing G
    assert d.J_state_feedback <= output_feedback_cost(A, B, C, QA, R, EX.X0, GA)


def test_separation_principle():
    d = lqg(A, B, C, QA, R, W=W_RATES, V=V_LOW)
    lam = np.sort_complex(np.linalg.eigvals(d.closed_loop.A))
    parts = np.sort_complex(np.concatenate([
        np.linalg.eigvals(A - B @ d.regulator_gain), np.linalg.eigvals(A - d.estimator_gain @ C)]))
    # eigenvalues up to 6e5 rad/s from a 20 x 20 matrix with entries to 1e8: 1e-8 relative
    assert np.max(np.abs(lam - parts) / np.abs(parts)) < 1e-8
    assert d.closed_loop.is_stable()


# ------------------------------------------------------------------------------ LQR limit
def test_noise_free_full_state_measurement_gives_the_lqr_gain():
    """C = full state (scaled by the balancing D^-1), V = eps I -> the compensator's transfer
    -K (jw - A + BK + LC)^-1 L tends to -K_lqr at every frequency, the error falling like
    sqrt(eps) (the Kalman gain grows like eps^-1/2)."""
    reg = continuous_riccati(A, B, QA, R)
    d = balancing_scale(A)
    Cf = np.diag(1.0 / d)
    errors = []
    for eps in (1e-10, 1e-12, 1e-14):
        comp = lqg(A, B, Cf, QA, R, W=np.diag(d**2), V=eps * np.eye(10)).compensator
        err = 0.0
        for w in (0.0, 376.0, 2330.0, 6536.0, 12919.0, 20753.0):  # DC and the five modes
            H = comp.C @ np.linalg.solve(1j * w * np.eye(10) - comp.A, comp.B) + comp.D
            err = max(err, _rel(H @ Cf, -reg.gain))
        errors.append(err)
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    # a factor 100 in eps gives a factor 10 in the error (sqrt); 5-20 allows the constant to vary
    assert np.all((ratios > 5) & (ratios < 20)), errors
    assert errors[-1] < 5e-3, errors


def test_full_state_limit_on_a_well_scaled_system():
    rng = np.random.default_rng(4)
    n = 6
    Am = scipy.linalg.block_diag(*[[[0, 1], [-w * w, -0.02 * w]] for w in (1.0, 2.5, 4.0)])
    Bm = rng.standard_normal((n, 2))
    reg = continuous_riccati(Am, Bm, np.eye(n), np.eye(2))
    comp = lqg(Am, Bm, np.eye(n), np.eye(n), np.eye(2), W=np.eye(n), V=1e-12 * np.eye(n))
    H0 = comp.compensator.C @ np.linalg.solve(-comp.compensator.A, comp.compensator.B)
    # L ~ 1e6 against |A| ~ 16: the error is about |A| / |L| ~ 1e-5
    assert _rel(H0, -reg.gain) < 1e-4


# ------------------------------------------------------------------------------ paper model
def test_lqg_alone_leaves_mode_5_less_damped_than_G_a():
    """Measured fact, kept as a test: the LQR of Q(a), R = I damps modes 1-4 far more than
    the static G(a), but mode 5 less (about 0.106 against 0.510): Q(a) hardly weights it."""
    d = lqg(A, B, C, QA, R, W=W_RATES, V=V_LOW)
    static = match_modes(A, A - B @ GA @ C).zeta
    reg = d.regulator.zeta
    assert np.all(reg[:4] > static[:4])
    assert reg[4] < static[4]
    assert static[4] == pytest.approx(0.5096, abs=1e-4)  # Table 6, G(a), mode 5


def test_lqg_with_damping_floor_damps_every_mode_at_least_as_G_a():
    static = match_modes(A, A - B @ GA @ C).zeta
    d = lqg(A, B, C, QA, R, W=W_RATES, V=V_LOW, zeta_min=static, zeta_min_estimator=static)
    # every mode of the closed loop is a regulator or an estimator mode (separation)
    assert np.all(d.regulator.zeta >= static - 1e-9)
    assert np.all(d.estimator.zeta >= static - 1e-9)
    lam = np.linalg.eigvals(d.closed_loop.A)
    assert np.min(-lam.real / np.abs(lam)) >= np.min(static) - 1e-9
    # only mode 5 needed the floor, and the weight added is reported
    assert d.regulator.floor_weights[4] > 0 and np.all(d.regulator.floor_weights[:4] == 0)
    # the added weight is |psi_5^T x|^2: it vanishes on the eigenvectors of modes 1-4
    lam, V = np.linalg.eig(A)
    added = d.Q - QA
    for i in np.flatnonzero(np.abs(lam) < 0.9 * np.max(np.abs(lam))):
        assert np.linalg.norm(added @ V[:, i]) < 1e-9 * np.linalg.norm(added) * \
            np.linalg.norm(V[:, i])
    table = lqg_damping_table(A, B, C, {"G(a)": GA, "LQG": d})
    assert list(dict.fromkeys(table.columns.get_level_values(0))) == [
        "no control", "G(a)", "LQG regulator", "LQG estimator"]
    assert np.allclose(table[("G(a)", "zeta [-]")], static)
    # the table matches the estimator modes with A's eigenvectors, the floor with those of A^T
    # (the dual problem); the closed loop is non-normal, so the two can pair differently: both
    # meet the floor
    assert np.all(table[("LQG regulator", "zeta [-]")] >= static - 1e-9)
    assert np.all(table[("LQG estimator", "zeta [-]")] >= static - 1e-9)
    # Table 6 "with control, G(a)" to the printed digits
    assert np.allclose(table[("G(a)", "zeta [-]")], [0.1098, 0.1607, 0.0402, 0.0208, 0.5096],
                       atol=5e-5)


# ------------------------------------------------------------------------------ discrete
def test_discrete_noise_scalar_closed_form():
    a, w, dt = 3.0, 2.0, 0.1
    # int_0^dt e^{-2 a s} w ds = w (1 - e^{-2 a dt}) / (2 a)
    Wd = discrete_noise(np.array([[-a]]), np.array([[w]]), dt)
    assert Wd[0, 0] == pytest.approx(w * (1 - np.exp(-2 * a * dt)) / (2 * a), rel=1e-13)


def test_zoh_matches_expm_definition():
    dt = 5e-5
    Ad, Bd = zoh(A, B, dt)
    assert _rel(Ad, scipy.linalg.expm(A * dt)) < 1e-10
    # Bd = A^-1 (Ad - I) B (A is invertible)
    assert _rel(Bd, np.linalg.solve(A, (Ad - np.eye(10)) @ B)) < 1e-7


def test_filterpy_steady_gain_equals_scipy_discrete_riccati():
    d = lqg_discrete(A, B, C, QA, R, W=W_RATES, V=V_LOW, dt=5e-5)
    # start far from the steady state (the gain does not depend on the data); the slowest
    # estimator pole (|z| = 0.99891 per sample, P converges as |z|^2k) needs 1.3e4 steps to 1e-12
    run = run_kalman_filter(d.Ad, C, d.Wd, d.Vd, np.zeros((20000, 2)), P0=10 * d.Wd)
    S = scipy.linalg.solve_discrete_are(d.Ad.T, C.T, d.Wd, d.Vd)
    M = S @ C.T @ np.linalg.inv(C @ S @ C.T + d.Vd)
    assert _rel(run.gain, M) < 1e-8
    assert _rel(run.P_prior, S) < 1e-8
    assert _rel(d.estimator_gain, M) < 1e-8
    assert max(d.residuals) < 1e-10


def test_discrete_lqr_tends_to_continuous_lqr():
    reg = continuous_riccati(A, B, QA, R)
    errors = [_rel(lqg_discrete(A, B, C, QA, R, W=W_RATES, V=V_LOW, dt=dt).regulator_gain, reg.gain)
              for dt in (1e-5, 1e-6)]
    # the sampled-data optimum differs from the continuous one by O(dt)
    assert 5 < errors[0] / errors[1] < 20 and errors[1] < 0.02, errors


def test_discrete_compensator_equals_the_filterpy_loop():
    """The compensator matrices reproduce the controller run with filterpy on a simulated
    plant: update with y_k, u_k = -K x_hat_k, predict."""
    d = lqg_discrete(A, B, C, QA, R, W=W_RATES, V=V_LOW, dt=5e-5)
    x0 = np.concatenate([np.full(5, 1e-3), np.zeros(5)])
    resp = compensator_response(A, B, C, d, x0, duration=0.01)
    from filterpy.kalman import KalmanFilter

    kf = KalmanFilter(dim_x=10, dim_z=2, dim_u=2)
    kf.F, kf.B, kf.H, kf.Q, kf.R = d.Ad, d.Bd, C, d.Wd, d.Vd
    kf.P = d.S.copy()
    x = x0.copy()
    u_ref = []
    for _ in range(resp.t.size):
        kf.update((C @ x)[:, None])
        u = -d.regulator_gain @ kf.x[:, 0]
        u_ref.append(u)
        kf.predict(u=u[:, None])
        x = d.Ad @ x + d.Bd @ u
    assert _rel(resp.u, np.array(u_ref)) < 1e-9
    assert resp.t[1] == pytest.approx(5e-5)


def test_static_gain_as_compensator_matches_A_minus_BGC():
    loop = closed_loop(A, B, C, GA)
    assert np.allclose(loop.A, A - B @ GA @ C, rtol=1e-14, atol=0)
    comp = Compensator.static(GA)
    assert comp.n_states == 0 and np.array_equal(comp.D, -GA)


# ------------------------------------------------------------------------------ match
def test_pair_modes_identity_and_overdamped():
    p = match_modes(A, A)
    assert np.allclose(p.zeta, p.zeta_ref) and np.allclose(p.omega, p.omega_ref)
    # a mode made overdamped (two real eigenvalues) reports zeta = 1
    Am = np.array([[0.0, 1.0, 0, 0], [-1.0, -0.02, 0, 0], [0, 0, 0, 1.0], [0, 0, -100.0, -0.2]])
    Ac = Am.copy()
    Ac[3, 3] = -30.0  # zeta = 1.5: real eigenvalues
    p = match_modes(Am, Ac)
    assert p.zeta[1] == 1.0 and p.zeta[0] == pytest.approx(0.01)


# ------------------------------------------------------------------------------ bad input
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"W": np.eye(3), "V": V_LOW}, "W must have shape"),
        ({"W": W_RATES, "V": np.zeros((2, 2))}, "V must be positive definite"),
        ({"W": W_RATES, "V": V_LOW, "zeta_min": [0.1, 0.2]}, "zeta_min must have shape"),
        ({"W": W_RATES, "V": V_LOW, "zeta_min": [1.0] * 5}, "zeta_min must be below 1"),
    ],
)
def test_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        lqg(A, B, C, QA, R, **kwargs)


def test_a_given_filter_solution_gives_the_design_solved_from_scratch():
    """The filter depends on A, C, W, V only: reusing one design's estimator for another R
    (a sweep over R, design.analysis.tradeoff) gives that R's design, bit for bit."""
    first = lqg(A, B, C, QA, R, W=W_RATES, V=V_LOW)
    fresh = lqg(A, B, C, QA, 10 * R, W=W_RATES, V=V_LOW)
    reused = lqg(A, B, C, QA, 10 * R, W=W_RATES, V=V_LOW, estimator=first.estimator)
    assert reused.estimator is first.estimator
    for name in ("regulator_gain", "estimator_gain", "P", "S", "W"):
        assert np.array_equal(getattr(reused, name), getattr(fresh, name)), name
    assert np.array_equal(reused.closed_loop.A, fresh.closed_loop.A)
    assert reused.J_state_feedback == fresh.J_state_feedback
    assert not np.array_equal(reused.regulator_gain, first.regulator_gain)  # (another R)


def test_a_filter_solution_of_another_size_is_refused():
    # a double integrator with one sensor
    other = lqg(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]),
                np.array([[1.0, 0.0]]), np.eye(2), np.eye(1), W=np.eye(2), V=np.eye(1))
    with pytest.raises(ValueError, match=r"estimator must be the Riccati solution of a filter of "
                       r"10 states and 2 sensors \(P 10 x 10, gain 2 x 10\), got P 2 x 2, "
                       r"gain 1 x 2"):
        lqg(A, B, C, QA, R, W=W_RATES, V=V_LOW, estimator=other.estimator)


@pytest.mark.parametrize(("change", "match"), [
    ({"W": 2 * W_RATES}, "estimator was solved for another process noise W"),
    ({"V": 2 * V_LOW}, "estimator was solved for another sensor noise V"),
    ({"zeta_min_estimator": [0.1] * 5}, "give zeta_min_estimator or estimator, not both"),
    ({"estimator": "regulator"}, "estimator was solved for another process noise W"),
    ({"estimator": "design"}, "estimator must be a RiccatiSolution .an LQGDesign's .estimator., "
                              "got LQGDesign"),
])
def test_a_filter_solution_for_other_weights_is_refused(change, match):
    first = lqg(A, B, C, QA, R, W=W_RATES, V=V_LOW)
    kwargs = {"W": W_RATES, "V": V_LOW, "estimator": first.estimator}
    kwargs.update(change)
    which = kwargs["estimator"]
    if isinstance(which, str):  # m = r here: the regulator's has the filter's shapes
        kwargs["estimator"] = first.regulator if which == "regulator" else first
    with pytest.raises(ValueError, match=match):
        lqg(A, B, C, QA, 10 * R, **kwargs)


def test_bad_dt():
    with pytest.raises(ValueError, match="dt must be a positive number"):
        lqg_discrete(A, B, C, QA, R, W=W_RATES, V=V_LOW, dt=0.0)


def test_time_histories_static_and_lqg(data_dir):
    from design.analysis.simulation import initial_response, pluck_state
    from ident import build_model, load_description

    beam = build_model(load_description(data_dir / "beam" / "paper_beam.toml"))
    x0 = pluck_state(beam, deflection=1e-3)
    Z = beam.recovery_outputs(quantity="velocity")[[beam.recovery_labels.index("tip")]]
    ref = initial_response(A, B, C, GA, x0, duration=0.05, dt=1e-5, Z=Z)
    same = compensator_response(A, B, C, GA, x0, duration=0.05, dt=1e-5, Z=Z)
    # the static gain as a compensator is the same loop, sampled the same way
    assert np.max(np.abs(same.z - ref.z)) <= 1e-12 * np.max(np.abs(ref.z))
    assert np.max(np.abs(same.u - ref.u)) <= 1e-12 * np.max(np.abs(ref.u))
    d = lqg(A, B, C, QA, R, W=W_RATES, V=V_LOW)
    resp = compensator_response(A, B, C, d, x0, duration=0.05, dt=1e-5, Z=Z)
    # u = -K x_hat with x_hat(0) = 0: no voltage at t = 0, then the estimate catches up
    assert np.all(resp.u[0] == 0) and np.max(np.abs(resp.u)) > 0
    tip = np.abs(resp.z[:, 0])
    assert tip[-500:].max() < 0.3 * tip[:500].max()

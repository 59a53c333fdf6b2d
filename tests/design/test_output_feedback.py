"""Optimal static output feedback (Eqs. 53-58): the paper's Tables 4 and 5, the LQR limit,
invariants, derivatives and bad input."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from design.solvers.output_feedback import (
    NoStabilizingGainError,
    _balance,
    _Problem,
    _trust_region_step,
    off_diagonal_penalty,
    optimal_output_feedback,
    output_feedback_cost,
)
from design.studies.paper import load_paper_example

EX = load_paper_example()
R, X0 = EX.R, EX.X0
DIAGONAL = np.eye(2, dtype=bool)


def _lyapunov_residuals(A, B, C, Q, R, X0, res):
    """Relative residuals of Eqs. (55) and (56a) at the result."""
    Ac = A - B @ res.G @ C
    GC = res.G @ C
    rK = Ac.T @ res.cost_gramian + res.cost_gramian @ Ac + Q + GC.T @ R @ GC
    rL = Ac @ res.covariance_gramian + res.covariance_gramian @ Ac.T + X0
    scale_K = np.abs(Ac.T).max() * np.abs(res.cost_gramian).max() + np.abs(Q).max()
    scale_L = np.abs(Ac).max() * np.abs(res.covariance_gramian).max() + np.abs(X0).max()
    return np.abs(rK).max() / scale_K, np.abs(rL).max() / scale_L


def _random_modal_system(rng, n_modes, m, r):
    """Lightly damped modal system: blocks [[0, 1], [-w^2, -2 z w]], random B, rate outputs."""
    omega = np.sort(rng.uniform(1.0, 50.0, n_modes))
    zeta = rng.uniform(0.005, 0.05, n_modes)
    n = 2 * n_modes
    A = np.zeros((n, n))
    for k, (w, z) in enumerate(zip(omega, zeta, strict=True)):
        A[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = [[0, 1], [-w * w, -2 * z * w]]
    B = np.zeros((n, m))
    B[1::2] = rng.standard_normal((n_modes, m))
    C = np.zeros((r, n))
    C[:, 1::2] = rng.standard_normal((r, n_modes))
    return A, B, C


# -------------------------------------------------------------------------------- Table 4
@pytest.mark.parametrize("case", ["a", "b", "c"])
def test_table4_from_zero_gain(case):
    Q = EX.Q[case]
    printed = EX.table4[case]
    J_printed = output_feedback_cost(EX.A, EX.B, EX.C, Q, R, X0, printed)
    res = optimal_output_feedback(EX.A, EX.B, EX.C, Q, R, X0)
    assert res.converged, res.message
    assert np.array_equal(res.G0, np.zeros((2, 2)))  # A is stable: G0 = 0
    # The printed gain is near, not at, the minimum (data/paper/ERRATA.md): J no larger than at
    # the printed gain, and elements of the minimizer differ from the printed ones by up to 15 %.
    assert res.J <= J_printed
    assert np.all(np.abs(res.G - printed) <= 0.20 * np.abs(printed))
    # Invariants: J = tr(K X0) (no penalty), Lyapunov residuals at rounding level, stability.
    assert res.J == pytest.approx(np.trace(res.cost_gramian @ X0), rel=1e-12)
    rK, rL = _lyapunov_residuals(EX.A, EX.B, EX.C, Q, R, X0, res)
    assert rK < 1e-10 and rL < 1e-10
    assert np.max(np.linalg.eigvals(EX.A - EX.B @ res.G @ EX.C).real) < 0
    # The history of J decreases monotonically (every accepted step decreases J).
    assert np.all(np.diff(res.history) <= 0)


@pytest.mark.parametrize("case", ["a", "b", "c"])
def test_both_methods_reach_the_same_cost(case):
    Q = EX.Q[case]
    newton = optimal_output_feedback(EX.A, EX.B, EX.C, Q, R, X0, method="newton")
    # rtol 1e-8 bounds the remaining decrease of J to about 1e-8 relative: enough for a 1e-6
    # comparison while keeping the (slow) reference iteration to ~1,500 steps.
    mc = optimal_output_feedback(
        EX.A, EX.B, EX.C, Q, R, X0, method="moerder-calise", rtol=1e-8
    )
    assert newton.converged and mc.converged
    assert mc.J == pytest.approx(newton.J, rel=1e-6)
    assert mc.lyapunov_solves > 10 * newton.lyapunov_solves


def test_gradient_and_hessian_match_finite_differences():
    """Analytic gradient and Hessian-vector products against central differences of J."""
    rng = np.random.default_rng(7)
    A, B, C = _random_modal_system(rng, 4, 2, 3)
    Q = np.eye(8)
    W = off_diagonal_penalty(0.3, (2, 3))
    free = np.ones((2, 3), dtype=bool)
    prob = _Problem(*_balance(A, B, C, Q, np.eye(8)), np.eye(2), W, free)
    G = 0.05 * rng.standard_normal((2, 3))
    p = prob.complete(prob.point(G))
    theta = prob.to_vector(G)

    def five_point(f, v, h=1e-4):
        # fourth-order central difference: truncation O(h^4), rounding eps*|f|/h; at h = 1e-4
        # both are below 1e-7 relative here (measured: 2e-8), so 1e-6 is a real check
        return (-f(theta + 2 * h * v) + 8 * f(theta + h * v) - 8 * f(theta - h * v)
                + f(theta - 2 * h * v)) / (12 * h)

    def J(t):
        return prob.point(prob.to_gain(t)).J

    def grad(t):
        return prob.complete(prob.point(prob.to_gain(t))).g

    fd = np.array([five_point(J, e) for e in np.eye(6)])
    assert np.allclose(p.g, fd, rtol=1e-6, atol=0)
    v = rng.standard_normal(6)
    Hv = prob.hessp(p, v)
    assert np.allclose(Hv, five_point(grad, v), rtol=1e-6, atol=1e-9 * np.abs(Hv).max())


def test_eigenbasis_hessian_equals_hessian_vector_products():
    """The exact Hessian (eigenbasis, no Lyapunov solves) against the Schur-form products,
    with a penalty and a structure (held entries dropped)."""
    rng = np.random.default_rng(11)
    A, B, C = _random_modal_system(rng, 6, 3, 4)
    n = A.shape[0]
    W = off_diagonal_penalty(0.7, (3, 4))
    free = np.ones((3, 4), dtype=bool)
    free[0, 3] = free[2, 0] = False
    prob = _Problem(*_balance(A, B, C, np.eye(n), np.eye(n)), 0.5 * np.eye(3), W, free)
    p = prob.complete(prob.point(prob.to_gain(0.01 * rng.standard_normal(10))))
    solves = prob.lyapunov_solves
    H = prob.hessian(p)
    assert prob.lyapunov_solves == solves  # no Lyapunov equation solved for it
    assert prob.eigendecompositions == 1
    H_products = np.column_stack([prob.hessp(p, e) for e in np.eye(10)])
    # both are exact up to rounding in the transformations (cond(V) ~ 10 here): 1e-9 is
    # thousands of times the measured 1e-12 and far below any modelling error
    assert H.shape == (10, 10)
    assert np.allclose(H, H.T, rtol=0, atol=1e-14 * np.abs(H).max())
    assert np.allclose(H, H_products, rtol=0, atol=1e-9 * np.abs(H).max())


def test_defective_closed_loop_falls_back_to_hessian_products():
    """A closed loop with a Jordan block has no eigenbasis: the Hessian is refused (None),
    and the Newton iteration uses Steihaug-CG on products there."""
    A = np.array([[-1.0, 1.0], [0.0, -1.0]])  # defective: double eigenvalue, one eigenvector
    B = np.array([[0.0], [1.0]])
    C = np.array([[1.0, 0.0]])
    prob = _Problem(*_balance(A, B, C, np.eye(2), np.eye(2)), np.eye(1), np.zeros((1, 1)),
                    np.ones((1, 1), dtype=bool))
    p0 = prob.complete(prob.point(np.zeros((1, 1))))
    assert prob.hessian(p0) is None
    res = optimal_output_feedback(A, B, C, np.eye(2), np.eye(1), np.eye(2))
    assert res.converged, res.message
    assert res.lyapunov_solves > 2 * (res.iterations + 1)  # Hessian products were used
    # the minimizer by a dense scan of the scalar gain, to the scan's resolution
    grid = np.linspace(-0.99, 3.0, 4001)
    J = [output_feedback_cost(A, B, C, np.eye(2), np.eye(1), np.eye(2), [[g]]) for g in grid]
    assert abs(res.G[0, 0] - grid[int(np.argmin(J))]) <= 1e-3
    assert res.J <= min(J)


def test_exact_and_product_hessians_reach_the_same_minimizer(monkeypatch):
    """Newton with the exact Hessian and with CG on products (eigenbasis refused) agree."""
    Q = EX.Q["b"]
    exact = optimal_output_feedback(EX.A, EX.B, EX.C, Q, R, X0)
    monkeypatch.setattr(_Problem, "hessian", lambda self, p: None)
    products = optimal_output_feedback(EX.A, EX.B, EX.C, Q, R, X0)
    assert exact.converged and products.converged
    assert exact.eigendecompositions > 0 and products.eigendecompositions == 0
    # rtol 1e-10 on the predicted decrease: J agrees to ~1e-10, G to ~sqrt(1e-10) at worst
    assert products.J == pytest.approx(exact.J, rel=1e-9)
    assert np.allclose(products.G, exact.G, rtol=1e-4)


def _check_trust_region_solution(g, H, M, radius, s, sHs):
    """More-Sorensen conditions: (H + lam M) s = -g, lam >= 0, |s|_M <= radius,
    lam (radius - |s|_M) = 0, H + lam M positive semidefinite."""
    assert sHs == pytest.approx(float(s @ H @ s), rel=1e-10, abs=1e-12)
    norm = float(np.sqrt(s @ M @ s))
    assert norm <= radius * (1 + 1e-10)
    # lam from the residual along M s (least squares), then every condition
    Ms = M @ s
    lam = float(-(g + H @ s) @ Ms / (Ms @ Ms)) if norm > 0 else 0.0
    assert lam >= -1e-9 * np.abs(H).max()
    assert np.allclose(H @ s + lam * Ms, -g, atol=1e-9 * (np.abs(g).max() + np.abs(H).max()))
    if lam > 1e-9 * np.abs(H).max():
        assert norm == pytest.approx(radius, rel=1e-9)
    assert np.linalg.eigvalsh(H + lam * M).min() >= -1e-9 * np.abs(H).max()


@pytest.mark.parametrize(
    "kind", ["interior", "boundary", "indefinite", "hard", "near hard", "singular"])
def test_trust_region_subproblem_is_solved_exactly(kind):
    rng = np.random.default_rng(3)
    X = rng.standard_normal((5, 5))
    M = X @ X.T + 5 * np.eye(5)  # the metric H0
    Y = rng.standard_normal((5, 5))
    Qo, _ = np.linalg.qr(Y)
    Lc = np.linalg.cholesky(M)
    mu = {"interior": [0.5, 1.0, 2.0, 3.0, 4.0], "boundary": [0.5, 1.0, 2.0, 3.0, 4.0],
          "singular": [0.0, 1.0, 2.0, 3.0, 4.0]}.get(kind, [-1.0, 0.5, 1.0, 2.0, 3.0])
    H = Lc @ Qo @ np.diag(mu) @ Qo.T @ Lc.T
    H = 0.5 * (H + H.T)
    g = rng.standard_normal(5)
    if kind in ("hard", "near hard"):
        # no (or a 1e-11) gradient component along the lowest eigenvector, in the metric's
        # coordinates: the solution's lambda is at (or 1e-12 above) -mu_min
        gt = np.linalg.solve(Lc, g)
        gt -= (Qo[:, 0] @ gt) * Qo[:, 0]
        if kind == "near hard":
            gt += 1e-11 * Qo[:, 0]
        g = Lc @ gt
    radius = {"indefinite": 0.5, "hard": 10.0, "near hard": 10.0, "singular": 0.5}.get(kind)
    if radius is None:
        newton = np.linalg.solve(H, -g)
        newton_norm = float(np.sqrt(newton @ M @ newton))
        radius = 2 * newton_norm if kind == "interior" else 0.3 * newton_norm
    s, sHs = _trust_region_step(g, H, Lc, radius)
    _check_trust_region_solution(g, H, M, radius, s, sHs)
    if kind == "interior":
        assert np.allclose(s, np.linalg.solve(H, -g), rtol=1e-12)
    else:
        assert float(np.sqrt(s @ M @ s)) == pytest.approx(radius, rel=1e-9)
    if kind in ("hard", "near hard"):
        # the model value against the hard-case optimum: lambda = 1, t = t_perp + tau u_0
        gt = np.linalg.solve(Lc, g)
        t_perp = -np.linalg.lstsq(Qo @ np.diag(np.array(mu) + 1.0) @ Qo.T, gt, rcond=1e-12)[0]
        t_perp -= (Qo[:, 0] @ t_perp) * Qo[:, 0]
        tau = np.sqrt(radius**2 - t_perp @ t_perp)
        t_best = t_perp + tau * Qo[:, 0]
        s_best = np.linalg.solve(Lc.T, t_best)
        best = g @ s_best + 0.5 * s_best @ H @ s_best
        assert g @ s + 0.5 * sHs == pytest.approx(best, rel=1e-8)


def test_trust_region_step_in_degenerate_regions():
    """A zero region gives a zero step; one too small for |g| / radius to be finite gives the
    steepest-descent step to its boundary (no overflow, no division by zero)."""
    H = np.diag([-1.0, 2.0])
    Lc = np.eye(2)
    g = np.array([1.0, 1.0])
    s, sHs = _trust_region_step(g, H, Lc, 0.0)
    assert np.all(s == 0) and sHs == 0
    s, _ = _trust_region_step(g, H, Lc, 1e-310)
    assert np.allclose(s, -1e-310 * g / np.linalg.norm(g), rtol=1e-6, atol=0)


# -------------------------------------------------------------------------------- Table 5
def test_penalty_drives_off_diagonal_gains_to_the_diagonal_optimum():
    Q = EX.Q["a"]
    diag = optimal_output_feedback(EX.A, EX.B, EX.C, Q, R, X0, structure=DIAGONAL)
    assert diag.converged
    assert np.all(diag.G[~DIAGONAL] == 0)
    # Table 5's G_s(a): our diagonal-structure optimum is at least as good as the printed one.
    assert diag.J <= output_feedback_cost(EX.A, EX.B, EX.C, Q, R, X0, EX.table5["s"])
    # The printed g11 of G_s(a) is 5-digit; our diagonal optimum's g11 agrees to 1 %.
    assert diag.G[0, 0] == pytest.approx(EX.table5["s"][0, 0], rel=0.01)
    previous_off, previous_gap = np.inf, np.inf
    for nu in (1e14, 1e16, 1e18, 1e20):
        res = optimal_output_feedback(
            EX.A, EX.B, EX.C, Q, R, X0, penalty=off_diagonal_penalty(nu, (2, 2))
        )
        assert res.converged, res.message
        off = np.abs(res.G[~DIAGONAL]).max()
        gap = abs(res.J - diag.J) / diag.J
        assert off < previous_off and gap < previous_gap
        previous_off, previous_gap = off, gap
        # gamma(G) is part of J (Eq. 54)
        assert res.J == pytest.approx(np.trace(res.cost_gramian) + res.penalty_value, rel=1e-12)
    # at nu = 1e20 the off-diagonals are 1e-6 of the diagonal ones and J is within 1e-5
    assert previous_off < 1e-6 * np.abs(diag.G).max()
    assert previous_gap < 1e-5


def test_structure_mask_holds_entries_at_zero_with_moerder_calise():
    # A decentralized (diagonal) gain on a lightly damped 6-mode system with 3 collocated pairs.
    # (On the paper's Q(a) problem the diagonal case takes the reference iteration >20,000
    # steps: that is in the benchmark, not here.)
    rng = np.random.default_rng(11)
    A, B, _ = _random_modal_system(rng, 6, 3, 3)
    C = B.T.copy()  # collocated rate sensors
    mask = np.eye(3, dtype=bool)
    args = (A, B, C, np.eye(12), np.eye(3), np.eye(12))
    newton = optimal_output_feedback(*args, structure=mask)
    mc = optimal_output_feedback(*args, structure=mask, method="moerder-calise", rtol=1e-8)
    assert newton.converged and mc.converged
    assert np.all(mc.G[~mask] == 0) and np.all(newton.G[~mask] == 0)
    assert mc.J == pytest.approx(newton.J, rel=1e-6)
    # a stationary point of the structured problem (rtol 1e-10 on g^T H0^-1 g / J): the
    # gradient on the free entries has fallen by orders of magnitude from G0 = 0's
    assert newton.stationarity <= 1e-10
    prob = _Problem(*_balance(A, B, C, np.eye(12), np.eye(12)), np.eye(3), np.zeros((3, 3)),
                    mask)
    g0 = prob.complete(prob.point(np.zeros((3, 3)))).g  # gradient at G0 = 0, free entries
    assert np.abs(newton.gradient[mask]).max() < 1e-4 * np.abs(g0).max()


# -------------------------------------------------------------------------------- LQR limit
def _lqr(A, B, Q, R):
    P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(R, B.T @ P)


def test_full_state_output_gives_the_lqr_gain_on_the_paper_model():
    Q = EX.Q["b"] + 1e-6 * np.eye(10)
    res = optimal_output_feedback(EX.A, EX.B, np.eye(10), Q, R, X0, rtol=1e-14)
    assert res.converged
    G_lqr = _lqr(EX.A, EX.B, Q, R)
    # both are computed to ~1e-12; 1e-6 relative (in norm) is the acceptance tolerance
    assert np.linalg.norm(res.G - G_lqr) <= 1e-6 * np.linalg.norm(G_lqr)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_full_state_output_gives_the_lqr_gain_on_random_systems(seed):
    rng = np.random.default_rng(seed)
    n, m = 8, 3
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.5) * np.eye(n)  # stable
    B = rng.standard_normal((n, m))
    Xq = rng.standard_normal((n, n))
    Q = Xq @ Xq.T + 0.1 * np.eye(n)
    Rw = np.diag(rng.uniform(0.5, 2.0, m))
    res = optimal_output_feedback(A, B, np.eye(n), Q, Rw, np.eye(n), rtol=1e-14)
    assert res.converged
    G_lqr = _lqr(A, B, Q, Rw)
    assert np.linalg.norm(res.G - G_lqr) <= 1e-6 * np.linalg.norm(G_lqr)


# -------------------------------------------------------------------------------- unstable A
def test_unstable_plant_is_stabilized_first():
    # two oscillators, one with negative damping; a collocated rate sensor/actuator can fix it
    A = np.array([[0, 1, 0, 0], [-4, 0.2, 0, 0], [0, 0, 0, 1], [0, 0, -9, -0.1]], dtype=float)
    B = np.array([[0], [1], [0], [1]], dtype=float)
    C = B.T.copy()
    res = optimal_output_feedback(A, B, C, np.eye(4), np.eye(1), np.eye(4))
    assert res.converged
    assert np.max(np.linalg.eigvals(A - B @ res.G0 @ C).real) < 0
    assert np.max(np.linalg.eigvals(A - B @ res.G @ C).real) < 0
    assert res.J <= output_feedback_cost(A, B, C, np.eye(4), np.eye(1), np.eye(4), res.G0)


def test_unstabilizable_plant_is_a_clear_error():
    A = np.array([[0, 1, 0, 0], [-4, 0.2, 0, 0], [0, 0, 0, 1], [0, 0, -9, -0.1]], dtype=float)
    B = np.array([[0], [0], [0], [1]], dtype=float)  # cannot reach the unstable oscillator
    with pytest.raises(NoStabilizingGainError, match="uncontrollable from B"):
        optimal_output_feedback(A, B, B.T, np.eye(4), np.eye(1), np.eye(4))


def test_unstable_plant_that_static_feedback_cannot_stabilize():
    # double integrator with position output: u = -g y gives s^2 + g = 0, never asymptotically
    # stable (controllable and observable, so the PBH test passes and the search must give up)
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[1.0, 0.0]])
    with pytest.raises(NoStabilizingGainError, match="no stabilizing output-feedback gain"):
        optimal_output_feedback(A, B, C, np.eye(2), np.eye(1), np.eye(2))


# -------------------------------------------------------------------------------- bad input
GOOD = {"A": EX.A, "B": EX.B, "C": EX.C, "Q": EX.Q["a"], "R": R, "X0": X0}


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"A": np.ones((10, 9))}, r"A must have shape \(10, 10\)"),
        ({"B": np.ones((9, 2))}, r"B must have shape \(10, any\)"),
        ({"C": np.ones((2, 9))}, r"C must have shape \(any, 10\)"),
        ({"Q": np.ones((9, 9))}, r"Q must have shape \(10, 10\)"),
        ({"R": np.eye(3)}, r"R must have shape \(2, 2\)"),
        ({"A": np.where(np.eye(10) > 0, np.nan, EX.A)}, "A must be finite"),
        ({"B": np.full((10, 2), np.inf)}, "B must be finite"),
        ({"Q": np.triu(np.ones((10, 10)))}, "Q must be symmetric"),
        ({"Q": -np.eye(10)}, "Q must be positive semidefinite"),
        ({"R": np.diag([1.0, 0.0])}, "R must be positive definite"),
        ({"X0": np.diag([1.0] * 9 + [-1.0])}, "X0 must be positive definite"),
        ({"C": np.vstack([EX.C[0], EX.C[0]])}, "C must have full row rank 2"),
        # 1e300 I overflowed into NaN and an eigensolver's LinAlgError; the gain only depends
        # on the ratios, so the message says to scale
        ({"Q": 1e300 * np.eye(10)}, r"Q has entries up to 1e\+300: beyond 1e\+150 the cost's "
         r"products overflow double precision; scale Q, R and the penalty together"),
        ({"X0": 1e200 * np.eye(10)}, r"X0 has entries up to 1e\+200"),
    ],
)
def test_bad_input_names_the_argument(change, match):
    args = {**GOOD, **change}
    with pytest.raises(ValueError, match=match):
        optimal_output_feedback(**args)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"method": "newtonish"}, "method must be one of 'newton', 'moerder-calise'"),
        ({"method": "newt"}, "method must be one of"),  # never a substring test
        ({"structure": np.ones((2, 3), dtype=bool)}, r"structure must have shape \(2, 2\)"),
        ({"structure": np.zeros((2, 2), dtype=bool)}, "at least one gain entry free"),
        ({"penalty": -np.ones((2, 2))}, "penalty weights must be non-negative"),
        ({"G0": np.full((2, 2), 1.0)}, "G0 must stabilize"),
        ({"G0": np.ones((2, 2)) * 1e-5, "structure": DIAGONAL}, "G0 must be zero"),
        ({"rtol": -1.0}, "rtol must be a positive number"),
        ({"maxiter": 0}, "maxiter must be a positive integer"),
        ({"maxiter": 2.5}, "maxiter must be a positive integer"),
    ],
)
def test_bad_options_are_named(kwargs, match):
    with pytest.raises(ValueError, match=match):
        optimal_output_feedback(**GOOD, **kwargs)


def test_zero_cost_is_the_optimum():
    """Q = 0 at G0 = 0 gives J = 0, the global minimum: converged at once (was 0/0)."""
    A = np.array([[0.0, 1.0], [-1.0, -0.1]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[0.0, 1.0]])
    for method in ("newton", "moerder-calise"):
        res = optimal_output_feedback(A, B, C, np.zeros((2, 2)), np.eye(1), np.eye(2),
                                      method=method)
        assert res.converged and res.J == 0 and np.all(res.G == 0)
        # from a nonzero gain the minimum J = 0 is reached too: log J is unbounded below
        # there, so Newton models J itself (and lands on G = 0)
        res = optimal_output_feedback(A, B, C, np.zeros((2, 2)), np.eye(1), np.eye(2),
                                      method=method, G0=np.array([[0.5]]))
        assert res.converged, res.message
        assert res.J <= 1e-12 and np.abs(res.G).max() <= 1e-6


def test_nearly_dependent_outputs_do_not_break_the_iteration():
    """Two outputs 1e-8 apart pass the rank check, but C L C^T is numerically singular: the
    metric is regularized (not a LinAlgError), and the gain returned is stabilizing."""
    A = np.diag([-1.0, -2.0, -3.0, -4.0])
    A[0, 1] = A[2, 3] = 1.0
    B = np.eye(4)[:, :2] + 0.1
    C = np.array([[0.0, 1.0, 0.0, 1.0], [0.0, 1.0, 0.0, 1.0 + 1e-8]])
    res = optimal_output_feedback(A, B, C, np.eye(4), np.eye(2), np.eye(4))
    assert np.max(np.linalg.eigvals(A - B @ res.G @ C).real) < 0
    assert res.J <= output_feedback_cost(A, B, C, np.eye(4), np.eye(2), np.eye(4),
                                         np.zeros((2, 2)))


def test_unknown_keyword_is_an_error():
    with pytest.raises(TypeError):
        optimal_output_feedback(**GOOD, tolerance=1e-3)

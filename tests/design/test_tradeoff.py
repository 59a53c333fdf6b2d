"""The damping-voltage trade-off against independent computations.

Truths here come from scipy directly (eigenvalues, Lyapunov equations in their observability
form, matrix exponentials and quadrature), not from design.analysis.tradeoff.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from design.analysis.simulation import pluck_state, response_point
from design.analysis.tradeoff import (
    actuator_voltage,
    limits_table,
    tradeoff,
    transmission_zeros,
    weight_for_voltage,
)
from ident.fe.model import StructuralModel
from ident.foundation.errors import InputError

QA = np.diag([1.0, 6.218e-4, 1.0062e-5, 6.5785e-5, 9.8778e-8,
              1.0, 6.2181e-4, 1.0062e-5, 6.5785e-5, 9.8778e-8])  # Table 3, Q(a)
T = 0.25  # s, the record of the shipped design file


@pytest.fixture(scope="module")
def truth(data_dir):
    model = StructuralModel.load(data_dir / "recording" / "truth_model.npz")
    point = response_point(model)  # the truth keeps only the accelerometer rows
    return model, model.state_space(), pluck_state(model, tip_label=point, deflection=1e-3)


def _rms_dual(Ac, U, x0, duration):
    """RMS of u = U x, x' = Ac x, x(0) = x0 over [0, T], by the observability Gramian:
    int_0^T u_i^2 dt = x0^T (W_i - Phi^T W_i Phi) x0,  Ac^T W_i + W_i Ac + U_i^T U_i = 0."""
    Phi = scipy.linalg.expm(Ac * duration)
    out = []
    for row in U:
        W = scipy.linalg.solve_continuous_lyapunov(Ac.T, -np.outer(row, row))
        out.append(np.sqrt(x0 @ (W - Phi.T @ W @ Phi) @ x0 / duration))
    return np.array(out)


def _rms_modal(Ac, U, x0, duration):
    """RMS of u = U x, x' = Ac x, x(0) = x0 over [0, T] from the eigenvectors of Ac:
    u(t) = sum_j a_j exp(lam_j t), int_0^T u u* dt = sum_jk a_j conj(a_k) (exp(s_jk T) - 1) / s_jk
    with s_jk = lam_j + conj(lam_k)."""
    lam, V = np.linalg.eig(Ac)
    a = (U @ V) * np.linalg.solve(V, x0.astype(complex))[None, :]
    s = lam[:, None] + lam.conj()[None, :]
    integral = np.expm1(s * duration) / s
    return np.sqrt(np.einsum("ij,jk,ik->i", a, integral, a.conj()).real / duration)


def test_one_point_of_the_tradeoff(truth):
    _, ss, x0 = truth
    A, B, C = ss.A, ss.B, ss.C
    rho = 1e-3
    tr = tradeoff(ss, QA, np.eye(2), np.eye(10), excitation=np.outer(x0, x0), duration=T,
                  rho=[rho], designs=("full G", "diagonal G"))
    for d in range(2):
        G = tr.G[d, 0]
        Ac = A - B @ G @ C
        # closed-loop damping from the eigenvalues at that gain (no pair crosses at this gain,
        # so sorting by frequency matches the eigenvector matching of the trade-off)
        lam = np.linalg.eigvals(Ac)
        lam = lam[lam.imag > 0]
        lam = lam[np.argsort(np.abs(lam))]
        np.testing.assert_allclose(tr.zeta[d, 0], -lam.real / np.abs(lam), rtol=1e-9)
        # rms voltage from the dual Lyapunov equation (rtol: two solves of a well-conditioned
        # 10-state equation agree to ~1e-10; 1e-7 leaves room for expm)
        np.testing.assert_allclose(tr.u_rms[d, 0], _rms_dual(Ac, -G @ C, x0, T), rtol=1e-7)
        # J = tr(K X0), K from the cost Lyapunov equation (Eq. 55)
        K = scipy.linalg.solve_continuous_lyapunov(
            Ac.T, -(QA + C.T @ G.T @ (rho * np.eye(2)) @ G @ C))
        assert tr.J[d, 0] == pytest.approx(np.trace(K), rel=1e-8)
    assert not np.allclose(tr.G[1, 0] - np.diag(np.diag(tr.G[1, 0])), tr.G[0, 0])
    assert np.all(tr.G[1, 0][~np.eye(2, dtype=bool)] == 0)  # diagonal G: off-diagonal zero


def test_rms_and_peak_against_quadrature_of_the_response(truth):
    _, ss, x0 = truth
    A, B, C = ss.A, ss.B, ss.C
    G = np.array([[0.5, 0.1], [-0.05, 0.4]])
    Ac = A - B @ G @ C
    volt = actuator_voltage(Ac, -G @ C, np.outer(x0, x0), duration=T)
    # exact samples x_k = expm(Ac k h) x0 on a grid 4x finer than the voltage's peak grid
    n = 2**17
    h = T / n
    Phi = scipy.linalg.expm(Ac * h)
    x = np.empty((n + 1, 10))
    x[0] = x0
    for k in range(n):
        x[k + 1] = Phi @ x[k]
    u = x @ (-G @ C).T
    rms = np.sqrt(scipy.integrate.simpson(u**2, dx=h, axis=0) / T)
    np.testing.assert_allclose(volt.rms, rms, rtol=1e-6)  # Simpson on 131,072 intervals
    peak = np.max(np.abs(u), axis=0)
    # the peak is taken on 20 samples per period: at most 1 - cos(pi/20) = 1.2 % low
    assert np.all(volt.peak <= peak * (1 + 1e-9))
    assert np.all(volt.peak >= peak * np.cos(np.pi / 20))


@pytest.mark.parametrize(("duration", "rank"), [
    (T, 1), (0.013, 1), (T, 3), (2e-4, 2),
    (2.43e-4, 1)])  # 7 samples in 4 blocks of 2: the response grows past T, and the 8th
    # sample would raise the peaks (by 24 % and 42 %) if it were not left out
def test_the_peak_is_the_largest_of_its_samples(truth, duration, rank):
    """The peak voltage is the largest |u| over the samples t_i = i T / n, i = 0..n (20 per
    period of the fastest closed-loop oscillation), here computed one sample after the other;
    with the pluck (rank 1) and a random covariance of rank 2 or 3 (the largest of each
    actuator's sqrt(sum_j u_j^2) over the covariance's square-root columns), over records of
    several lengths; in the last, the computation's last block of samples reaches past the
    record's end, by a sample that would raise the peaks."""
    _, ss, x0 = truth
    A, B, C = ss.A, ss.B, ss.C
    G = np.array([[0.5, 0.1], [-0.05, 0.4]])
    Ac, U = A - B @ G @ C, -G @ C
    rng = np.random.default_rng(rank)
    L = x0[:, None] if rank == 1 else rng.standard_normal((10, rank)) * np.abs(x0)[:, None]
    volt = actuator_voltage(Ac, U, L @ L.T, duration=duration)
    fastest = np.max(np.abs(np.linalg.eigvals(Ac).imag))
    n = int(np.ceil(duration / (2 * np.pi / (20 * fastest))))
    Phi = scipy.linalg.expm(Ac * (duration / n))
    x, peak2 = L, np.zeros(2)
    for _ in range(n + 1):
        u = U @ x
        peak2 = np.maximum(peak2, np.sum(u * u, axis=1))
        x = Phi @ x
    # the same samples: both products of n factors Phi agree to round-off (~1e-13 measured
    # against a long-double recurrence; 1e-11 leaves margin)
    np.testing.assert_allclose(volt.peak, np.sqrt(peak2), rtol=1e-11)


def test_lqg_voltages_of_the_sweep_are_those_of_the_loop_and_robust(truth):
    """The LQG points of the sweep: the rms voltage of u = -K x_hat with the filter started at
    x_hat = 0, against the closed loop's modal solution in its coordinates (x, x_hat) for a
    slower filter (V = 1e-2 I); and, for the sweep's own fast filter (V = 1e-6 I, |L| ~ 1e7),
    unchanged by a change of A at round-off level, also at small gains, where the voltage is a
    small part of a stiff loop's response."""
    from design.compensators.lqg import lqg

    _, ss, x0 = truth
    A, B, C = ss.A, ss.B, ss.C
    ex = np.outer(x0, x0)
    rho = [1e2, 1.0, 1e-4]
    slow = tradeoff(ss, QA, np.eye(2), np.eye(10), excitation=ex, duration=T, rho=rho,
                    designs=("LQG",), V=1e-2 * np.eye(2))
    for k, rh in enumerate(slow.rho):
        loop = lqg(A, B, C, QA, rh * np.eye(2), W=np.eye(10), V=1e-2 * np.eye(2)).closed_loop
        # rtol: the two agree to 3e-9 or better here (the modal solution's eigenvectors of a
        # loop whose poles span 10 to 1.6e6 rad/s set the limit)
        np.testing.assert_allclose(slow.u_rms[0, k], _rms_modal(
            loop.A, loop.output, np.concatenate([x0, np.zeros(10)]), T), rtol=1e-7)
    fast = tradeoff(ss, QA, np.eye(2), np.eye(10), excitation=ex, duration=T, rho=rho,
                    designs=("LQG",))
    rng = np.random.default_rng(7)
    moved = ss.replace(A=A * (1 + 1e-12 * rng.standard_normal(A.shape)))
    again = tradeoff(moved, QA, np.eye(2), np.eye(10), excitation=ex, duration=T, rho=rho,
                     designs=("LQG",))
    # 1e-12 in A moves the filter gain by ~1e-6 relative and the voltages by 2e-8 or less
    # (measured); computed in the coordinates (x, x_hat) they moved by 3e-6 to 2e-5 here, and
    # by up to 1e-1 at rho = 100 on the shipped run's identified model
    np.testing.assert_allclose(again.u_rms, fast.u_rms, rtol=1e-6)
    assert np.all(fast.u_rms[0, 0] < fast.u_rms[0, -1])  # less gain, less voltage


def test_weight_for_voltage_meets_the_limit(truth):
    _, ss, x0 = truth
    A, B, C = ss.A, ss.B, ss.C
    vd = weight_for_voltage(ss, QA, np.eye(2), np.eye(10), excitation=np.outer(x0, x0),
                            duration=T, limit=5.0, structure="diagonal")
    assert vd.reached
    G = vd.result.G
    assert np.max(_rms_dual(A - B @ G @ C, -G @ C, x0, T)) == pytest.approx(5.0, rel=1e-3)
    # not reachable: the 1 mm pluck never needs 1 kV rms; the design at the cheapest weight
    far = weight_for_voltage(ss, QA, np.eye(2), np.eye(10), excitation=np.outer(x0, x0),
                             duration=T, limit=1e3, structure="full")
    assert not far.reached and np.max(far.voltage.rms) < 1e3


def test_transmission_zeros_make_the_loop_singular(truth):
    _, ss, _ = truth
    A, B, C = ss.A, ss.B, ss.C
    z = transmission_zeros(ss)
    scale = np.max(np.abs(np.linalg.eigvals(A)))
    at_origin = np.abs(z) < 1e-9 * scale  # rate sensors: H(s) = s (...), a zero at s = 0
    assert at_origin.sum() == 2 and np.allclose(C @ np.linalg.solve(-A, B), 0, atol=1e-12)
    assert (~at_origin).sum() > 0
    for s in z[~at_origin]:
        H = C @ np.linalg.solve(s * np.eye(10) - A, B)
        sv = np.linalg.svd(H, compute_uv=False)
        assert sv[-1] <= 1e-6 * sv[0]  # C (sI - A)^-1 B loses rank at a zero


def test_limits_say_what_caps_the_first_mode(truth):
    """The collocated pairs barely couple to mode 1: its zero is within a few % of the pole and
    no static gain adds more than about the spacing cap."""
    _, ss, x0 = truth
    tr = tradeoff(ss, QA, np.eye(2), np.eye(10), excitation=np.outer(x0, x0), duration=T,
                  rho=10.0 ** np.arange(0.0, -8.1, -2.0), designs=("diagonal G",))
    lim = limits_table(tr, limit=120.0)
    assert abs(lim.loc[1, "pole-zero spacing [-]"]) < 0.05
    assert lim.loc[1, "limited by"] == "pole-zero spacing"
    assert lim.loc[1, "zeta max diagonal G [-]"] - lim.loc[1, "zeta open [-]"] <= (
        1.5 * lim.loc[1, "spacing cap [-]"])


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"duration": 0.0}, "duration must be a positive"),
    ({"duration": T, "A_cl": np.eye(2)}, "not stable"),
])
def test_actuator_voltage_refuses(kwargs, match):
    args = {"A_cl": -np.eye(2), "U": np.ones((1, 2)), "X0": np.eye(2), **kwargs}
    with pytest.raises(InputError, match=match):
        actuator_voltage(args.pop("A_cl"), args.pop("U"), args.pop("X0"), **args)


@pytest.mark.parametrize("rank", [1, 2])
def test_peak_is_the_largest_sample_of_the_record_and_no_later(rank):
    # two lightly damped oscillators plucked from rest, the voltages their velocities: the slow
    # one's still grows at the record's end (0.8 of its quarter period). The peak is the largest
    # of the samples 0..T (20 per fastest period), each from its own matrix exponential here; a
    # sample past T would read more
    w, z = np.array([300.0, 1700.0]), np.array([0.02, 0.01])
    A = scipy.linalg.block_diag(*[np.array([[0.0, 1.0], [-wi**2, -2 * zi * wi]])
                                  for wi, zi in zip(w, z, strict=True)])
    U = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.3]])
    L = np.array([[1.0, 0.0, 0.7, 0.0]]).T if rank == 1 else np.array(
        [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.7, 0.0]]).T
    X0 = L @ L.T
    duration = 0.8 * (np.pi / 2) / w[0]
    steps = int(np.ceil(duration / (2 * np.pi / (20 * np.max(w * np.sqrt(1 - z**2))))))
    t = np.linspace(0.0, duration, steps + 1)

    def peak_over(times):
        return np.max([np.sqrt(np.diag(U @ (E := scipy.linalg.expm(A * ti)) @ X0 @ E.T @ U.T))
                       for ti in times], axis=0)

    direct = peak_over(t)
    assert np.any(peak_over(duration + t[1:64]) > 1.01 * direct)  # the record's end matters
    peak = actuator_voltage(A, U, X0, duration=duration).peak
    # the same samples, propagated in blocks: equal to rounding (1e-12 relative)
    np.testing.assert_allclose(peak, direct, rtol=1e-12)

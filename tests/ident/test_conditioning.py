"""Signal-conditioning feedback (Eqs. 29-38) against an independent loop construction."""

from __future__ import annotations

import numpy as np
import pytest

from ident.fe.beam import build_model
from ident.fe.conditioning import conditioned_system
from ident.fe.description import load_description, parse_description


@pytest.fixture(scope="module")
def model(data_dir):
    raw = load_description(data_dir / "beam" / "paper_beam.toml").to_dict()
    raw["damping"] = {"model": "modal", "ratios": [0.0178, 0.0041, 0.0038, 0.0022, 0.0023]}
    return build_model(parse_description(raw))


def _match(lam, ref, rtol):
    nearest = np.min(np.abs(lam[:, None] - ref[None, :]), axis=1)
    return np.all(nearest <= rtol * np.abs(lam))


# filters tuned near the model's first two modes (435 and 2873 rad/s); a third filter that reads
# sensor 1 and drives actuator 2 shows that any number of filters with any routing works
FILTERS = {
    "two": dict(omega_f=[440.0, 2900.0], Q=[2.0, 5.0], gain=[30.0, -12.0]),
    "three": dict(omega_f=[440.0, 2900.0, 800.0], Q=[2.0, 5.0, 1.0], gain=[30.0, -12.0, 8.0],
                  sensors=[0, 1, 0], actuators=[0, 1, 1]),
}


def _filter_blocks(omega_f, Q, gain):
    """Independent realization of Eq. (29): xi'' + (w/Q) xi' + w^2 xi = v_s, v_d = (G w/Q) xi'."""
    k = len(omega_f)
    A_f, B_f, C_f = np.zeros((2 * k, 2 * k)), np.zeros((2 * k, k)), np.zeros((k, 2 * k))
    for j, (w, q, g) in enumerate(zip(omega_f, Q, gain, strict=True)):
        A_f[2 * j:2 * j + 2, 2 * j:2 * j + 2] = [[0.0, 1.0], [-w * w, -w / q]]
        B_f[2 * j + 1, j] = 1.0
        C_f[j, 2 * j + 1] = g * w / q
    return A_f, B_f, C_f


def _routing(spec, model):
    k = len(spec["omega_f"])
    S = np.zeros((k, model.n_sensors))
    S[np.arange(k), spec.get("sensors", np.arange(k))] = 1.0
    P = np.zeros((model.n_actuators, k))
    P[spec.get("actuators", np.arange(k)), np.arange(k)] = 1.0
    return S, P


@pytest.mark.parametrize("case", list(FILTERS))
def test_coupled_system_equals_the_interconnection(model, case):
    spec = FILTERS[case]
    sys = conditioned_system(model, **{k: np.array(v) for k, v in spec.items()})
    plant = model.state_space()
    A_p, B_p, C_p = plant.A, plant.B, plant.C
    A_f, B_f, C_f = _filter_blocks(spec["omega_f"], spec["Q"], spec["gain"])
    S, P = _routing(spec, model)
    # plant input u = P v_d, filter input v_s = S y: the feedback loop in block form
    A_blk = np.block([[A_p, B_p @ P @ C_f], [B_f @ S @ C_p, A_f]])
    lam = np.linalg.eigvals(sys.A)
    # two eigen-solvers on different realizations of the same loop (entries up to ~1e9)
    assert _match(lam, np.linalg.eigvals(A_blk), 1e-9)
    assert _match(np.linalg.eigvals(A_blk), lam, 1e-9)
    # and the gains matter: the loop moves eigenvalues away from the uncoupled ones by > 0.1 %
    assert not _match(lam, np.concatenate([np.linalg.eigvals(A_p), np.linalg.eigvals(A_f)]), 1e-3)
    # frequency response u_ext -> y against the loop formula y = (I - G_p P F S)^-1 G_p u
    n_x = sys.A.shape[0]
    for omega in (300.0, 440.0, 2500.0):
        s = 1j * omega
        H = sys.C_y @ np.linalg.solve(s * np.eye(n_x) - sys.A, sys.B)
        G_p = C_p @ np.linalg.solve(s * np.eye(A_p.shape[0]) - A_p, B_p)
        w, q, g = (np.array(spec[k]) for k in ("omega_f", "Q", "gain"))
        F = np.diag(g * w / q * s / (s * s + w / q * s + w * w))  # Eq. (29) as a transfer
        H_ref = np.linalg.solve(np.eye(model.n_sensors) - G_p @ P @ F @ S, G_p)
        np.testing.assert_allclose(H, H_ref, rtol=1e-8)


def test_zero_gain_decouples(model):
    sys = conditioned_system(model, omega_f=np.array([500.0, 1500.0]), Q=np.array([2.0, 4.0]),
                             gain=np.zeros(2))
    A_p = model.state_space().A
    filt = np.concatenate([np.roots([1.0, w / q, w * w]) for w, q in ((500.0, 2.0),
                                                                       (1500.0, 4.0))])
    ref = np.concatenate([np.linalg.eigvals(A_p), filt])
    assert _match(np.linalg.eigvals(sys.A), ref, 1e-10)
    assert sys.state_labels[:2] == ("theta_1", "theta_2")
    assert sys.state_labels[-1] == "d/dt v_d2"
    assert sys.C_d.shape == (2, 14)


def test_bad_filters(model):
    three = dict(omega_f=np.ones(3), Q=np.ones(3), gain=np.ones(3))
    with pytest.raises(ValueError, match="3 filters need sensors given explicitly"):
        conditioned_system(model, **three)
    with pytest.raises(ValueError, match=r"sensors must be indices in 0\.\.1"):
        conditioned_system(model, **three, sensors=np.array([0, 1, 2]),
                           actuators=np.array([0, 1, 1]))
    with pytest.raises(ValueError, match="omega_f and Q must be positive"):
        conditioned_system(model, omega_f=np.array([-1.0]), Q=np.ones(1), gain=np.ones(1))
    with pytest.raises(ValueError, match="Q must have shape"):
        conditioned_system(model, omega_f=np.ones(2), Q=np.ones(3), gain=np.ones(2))

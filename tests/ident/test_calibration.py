"""Modal calibration: prescribed |lam| and zeta, the same M and mode shapes."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from ident.fe.beam import build_model
from ident.fe.calibration import calibrate_modes
from ident.fe.description import load_description

TABLE6_OMEGA = [375.98, 2330.2, 6535.8, 12919.0, 20753.0]
TABLE6_ZETA = [0.0178, 0.0041, 0.0038, 0.0022, 0.0023]


@pytest.fixture(scope="module")
def beam(data_dir):
    return build_model(load_description(data_dir / "beam" / "paper_beam.toml"))


def test_calibrated_beam_has_table6_modes(beam):
    truth = calibrate_modes(beam, TABLE6_OMEGA, TABLE6_ZETA, note="test")
    A = truth.state_space().A
    lam = np.linalg.eigvals(A)
    lam = lam[lam.imag > 0]
    lam = lam[np.argsort(np.abs(lam))]
    # exact in exact arithmetic; the eigen-solves leave ~1e-12 relative
    assert np.allclose(np.abs(lam), TABLE6_OMEGA, rtol=1e-10)
    assert np.allclose(-lam.real / np.abs(lam), TABLE6_ZETA, rtol=1e-8)
    assert np.array_equal(truth.M, beam.M)
    # same mode shapes: the a-priori mass-normalized modes diagonalize the new K and C
    _, Phi = scipy.linalg.eigh(beam.K, beam.M)
    for X in (truth.K, truth.C):
        D = Phi.T @ X @ Phi
        assert np.abs(D - np.diag(np.diag(D))).max() <= 1e-9 * np.abs(D).max()
    assert truth.provenance["calibration"]["note"] == "test"


def test_partial_calibration_keeps_higher_modes(beam):
    w0 = np.sqrt(scipy.linalg.eigvalsh(beam.K, beam.M))
    truth = calibrate_modes(beam, [400.0, 2500.0], [0.01, 0.02], zeta_rest=0.001)
    w = np.sqrt(scipy.linalg.eigvalsh(truth.K, truth.M))
    assert np.allclose(w[:2], [400.0, 2500.0], rtol=1e-12)
    assert np.allclose(w[2:], w0[2:], rtol=1e-12)


@pytest.mark.parametrize(
    ("omega", "zeta", "match"),
    [
        ([400.0, 300.0], [0.01, 0.01], "omega must be positive and increasing"),
        ([400.0], [1.5], r"zeta must be in \[0, 1\)"),
        ([400.0], [0.1, 0.1], r"zeta must have shape \(1,\)"),
        ([400.0, 1e5], [0.1, 0.1], "must stay below the first kept mode"),
    ],
)
def test_bad_targets(beam, omega, zeta, match):
    with pytest.raises(ValueError, match=match):
        calibrate_modes(beam, omega, zeta)

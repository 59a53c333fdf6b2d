"""Fixtures of the identification tests."""

from __future__ import annotations

import pytest

from ident.fe.beam import build_model
from ident.fe.calibration import calibrate_modes
from ident.fe.description import load_description


@pytest.fixture(scope="module")
def calibrated_paper_beam(data_dir):
    """The paper's beam (Guyan, five rotations) calibrated to Table 6's no-control modes: a
    truth with classical damping and the description's K_s, K_D and recovery."""
    beam = build_model(load_description(data_dir / "beam" / "paper_beam.toml"))
    return calibrate_modes(beam, [376.0, 2330.0, 6536.0, 12919.0, 20753.0],
                           [0.0178, 0.0041, 0.0038, 0.0022, 0.0023])

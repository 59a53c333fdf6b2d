"""piezo sweep and piezo spillover: the issue-6 tools from the command line."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from ident.fe.model import StructuralModel

RATIOS = "0.0178,0.0041,0.0038,0.0022,0.0023"


def _piezo(*args):
    return subprocess.run([sys.executable, "-m", "design", *map(str, args)],
                          capture_output=True, text=True, check=False)


def test_sweep_runs_and_resumes(data_dir, tmp_path):
    beam = data_dir / "beam" / "paper_beam.toml"
    args = ("sweep", beam, "--vary", "pair1.position=0:0.08:3", "--vary",
            "pair2.position=0.11:0.18:2", "--damping-ratios", RATIOS, "--out", tmp_path / "s")
    first = _piezo(*args)
    assert first.returncode == 0, first.stderr
    assert "6 designs (0 resumed, 6 evaluated)" in first.stdout
    table = pd.read_csv(tmp_path / "s" / "results.csv")
    assert len(table) == 6 and (table["status"] == "ok").all()
    again = _piezo(*args)
    assert "6 designs (6 resumed, 0 evaluated)" in again.stdout


def test_spillover_on_the_shipped_truth(data_dir, tmp_path):
    out = tmp_path / "sp"
    proc = _piezo("spillover", data_dir / "recording" / "truth_model.npz", "--beam",
                  data_dir / "beam" / "paper_beam.toml", "--elements", "20", "--out", out)
    assert proc.returncode == 0, proc.stderr
    record = json.loads((out / "spillover.json").read_text())
    assert record["stable"] is True and record["case"] == "Q(a)"
    table = pd.read_csv(out / "spillover.csv")
    assert (table["role"] == "designed").sum() == 5  # the model's 5 modes
    assert (table["role"] == "spillover").sum() == 2 * 20 - 5  # the rest of 20 elements' DOFs
    assert table["stable"].all()
    # the designed modes' open-loop damping is the model's, mode by mode in frequency order
    # (it was once sorted by value: mode 1 got 0.0022 and mode 5 0.0178)
    lam = np.linalg.eigvals(StructuralModel.load(data_dir / "recording" /
                                                 "truth_model.npz").state_space().A)
    lam = lam[lam.imag > 0]
    zeta = (-lam.real / np.abs(lam))[np.argsort(np.abs(lam))]
    designed = table[table["role"] == "designed"]
    np.testing.assert_allclose(designed["zeta open [-]"], zeta, rtol=1e-6)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (("sweep", "BEAM", "--vary", "pair1.position=0:0.08", "--out", "OUT"),
         "--vary must be KEY=START:STOP:NUM"),
        (("sweep", "BEAM", "--vary", "pair1.posit=0:1:3", "--out", "OUT"),
         "key must be one of"),
        (("nosuch",), "invalid choice"),
    ],
)
def test_usage_errors_are_one_line(data_dir, tmp_path, args, match):
    args = [str(data_dir / "beam" / "paper_beam.toml") if a == "BEAM" else
            str(tmp_path / "out") if a == "OUT" else a for a in args]
    proc = _piezo(*args)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("piezo: error:") and match in lines[0]
    assert not (tmp_path / "out").exists()

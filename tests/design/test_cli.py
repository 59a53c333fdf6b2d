"""The piezo command: reproduce writes every table and figure; bad input is one line, exit 2."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pandas as pd
import pytest

from design.cli import main
from design.studies.paper import default_data_dir
from ident.foundation.provenance import file_sha256


def test_reproduce_writes_tables_and_figures(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["reproduce", "--out", str(out), "--duration", "0.05"]) == 0
    names = {p.name for p in out.iterdir()}
    for k in (4, 5, 6, 7):
        assert {f"table{k}.csv", f"table{k}.md"} <= names
    for k in (5, 6, 7, 8):
        assert f"fig{k}.png" in names
        assert (out / f"fig{k}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "provenance.json" in names
    record = json.loads((out / "provenance.json").read_text())
    assert record["inputs"]["table2_A.csv"]["sha256"] == file_sha256(
        default_data_dir() / "table2_A.csv"
    )
    # the shipped beam description gives the tip velocity and the pluck initial state
    assert record["initial state"].startswith("pluck")
    assert record["beam model"]["inputs"]
    t6 = pd.read_csv(out / "table6.csv")
    # one row per mode; printed values beside computed ones, relative differences below 1 %
    assert len(t6) == 5
    diffs = t6.filter(like="rel. diff")
    assert diffs.shape[1] == 4 and (diffs.abs() < 0.01).all().all()
    printed = capsys.readouterr().out
    assert "table4" in printed and "wrote" in printed
    assert not any(p.name.startswith(".") for p in out.iterdir())  # no temporary file left


def test_python_dash_m_design_runs():
    proc = subprocess.run([sys.executable, "-m", "design", "--help"], capture_output=True,
                          text=True, check=False)
    assert proc.returncode == 0 and "reproduce" in proc.stdout


@pytest.mark.parametrize(
    ("breakage", "match"),
    [
        ("missing", "lacks table2_A.csv"),
        ("shape", r"expected shape \(10, 10\)"),
        ("text", "not a numeric CSV matrix"),
    ],
)
def test_bad_data_is_one_line_and_no_output(tmp_path, breakage, match):
    data = tmp_path / "data"
    shutil.copytree(default_data_dir(), data)
    target = data / "table2_A.csv"
    if breakage == "missing":
        target.unlink()
    elif breakage == "shape":
        target.write_text("1,2,3\n4,5,6\n")
    else:
        target.write_text("a,b\nc,d\n")
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "design", "reproduce", "--out", str(out), "--data", str(data)],
        capture_output=True, text=True, check=False,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("piezo: error:")
    assert pd.Series(lines).str.contains(match).any()
    assert "Traceback" not in proc.stderr
    assert not out.exists()

"""Resource guards and the messages of issue 14 (design side).

Time histories, spillover meshes and sweeps are refused before allocation, in one line naming
the option, the estimate and the limit (ident.foundation.limits); the commands exit 2 with
that one line and write nothing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from design.analysis.innovations import free_decay_segments, innovations_from_recording
from design.analysis.simulation import compensator_response, initial_response
from design.studies.sweep import (
    PlacementSweep,
    RobustnessSweep,
    WeightSweep,
    check_sweep_size,
    run_sweep,
)
from ident.fe.beam import build_model
from ident.fe.description import load_description
from ident.fe.full_model import mesh_for_elements
from ident.foundation.errors import InputError
from ident.foundation.limits import MAX_MEMORY_ENV, ResourceLimitError
from ident.recording import ChannelInfo, RecordingWriter, TestSetup

A = np.array([[0.0, 1.0], [-100.0, -0.2]])
B = np.array([[0.0], [1.0]])
C = np.array([[1.0, 0.0]])


@pytest.fixture(scope="module")
def beam(data_dir) -> Path:
    return data_dir / "beam" / "paper_beam.toml"


@pytest.fixture(scope="module")
def model_file(beam, tmp_path_factory) -> Path:
    return build_model(load_description(beam)).save(tmp_path_factory.mktemp("m") / "beam.npz")


def test_initial_response_refuses_a_long_history():
    with pytest.raises(ResourceLimitError, match=r"^duration: 1e\+09 s at dt 1e-05 s \(1e\+14 "
                       r"steps of 4 values\) would need about 3\.55 PiB of memory"):
        initial_response(A, B, C, None, [1.0, 0.0], duration=1e9, dt=1e-5)
    assert initial_response(A, B, C, None, [1.0, 0.0], duration=0.1, dt=1e-3).t.size == 101
    with pytest.raises(ResourceLimitError, match=r"^duration: 1e\+09 s at dt 1e-05 s .* PiB"):
        compensator_response(A, B, C, np.zeros((1, 1)), [1.0, 0.0], duration=1e9, dt=1e-5)


def test_piezo_design_refuses_a_design_file_duration(tmp_path, data_dir, model_file, piezo_error):
    text = (data_dir / "design" / "paper_cases.toml").read_text()
    design = tmp_path / "long.toml"
    design.write_text(text.replace("duration = 0.25", "duration = 1e9", 1))
    assert "duration = 1e9" in design.read_text()
    out = tmp_path / "out"
    line = piezo_error(["design", str(model_file), "--design", str(design),
                                    "--out", str(out)])
    assert "duration: 1e+09 s at dt" in line and "PiB of memory" in line
    assert not out.exists()


def test_piezo_design_names_a_bad_design_file(tmp_path, model_file, piezo_error):
    # already right before issue 14: kept as a regression test
    design = tmp_path / "bad.toml"
    design.write_text('version = 1\nduration = "x"\n')
    line = piezo_error(["design", str(model_file), "--design", str(design),
                                    "--out", str(tmp_path / "out")])
    assert "bad.toml: duration: must be a number" in line


def test_spillover_elements_are_checked_before_meshing(beam, model_file, tmp_path, piezo_error):
    with pytest.raises(ResourceLimitError, match=r"^n_elements: 100000 elements would need "
                       r"about 1\.16 TiB of memory"):
        mesh_for_elements(load_description(beam), 100000)
    out = tmp_path / "sp"
    line = piezo_error(["spillover", str(model_file), "--beam", str(beam),
                                    "--elements", "100000", "--out", str(out)])
    assert "n_elements: 100000 elements" in line and not out.exists()


def test_sweep_sizes_are_checked_before_listing_points(beam, tmp_path):
    big = np.linspace(0.0, 1.0, 10000)
    with pytest.raises(ResourceLimitError, match=r"^grid: 1e\+08 points would need about "
                       r"381 GiB"):
        PlacementSweep.from_description(load_description(beam), {
            "pair1.position": np.linspace(0.01, 0.05, 10000),
            "pair1.length": np.linspace(0.01, 0.02, 10000)})
    I2 = np.eye(2)
    with pytest.raises(ResourceLimitError, match=r"^q_scale x r_scale x nu: 1e\+08 points"):
        WeightSweep(A=A, B=B, C=C, Q=I2, R=np.eye(1), X0=I2, q_scale=tuple(big + 1),
                    r_scale=tuple(big + 1), n_modes=1)
    with pytest.raises(ResourceLimitError, match=r"^n_samples: 1e\+09 points"):
        RobustnessSweep(A=A, B=B, C=C, G=np.zeros((1, 1)), n_samples=10**9, n_modes=1)
    check_sweep_size(1000, "grid")  # small: accepted


def test_run_sweep_checks_the_size_of_any_sweep(tmp_path, monkeypatch):
    sweep = RobustnessSweep(A=A, B=B, C=C, G=np.zeros((1, 1)), n_samples=1000, n_modes=1)
    monkeypatch.setenv(MAX_MEMORY_ENV, "1M")
    with pytest.raises(ResourceLimitError, match=r"^sweep: 1e\+03 points .* above the limit "
                       "of 1 MiB"):
        run_sweep(sweep, tmp_path / "sw")
    assert not (tmp_path / "sw").exists()


def test_piezo_sweep_refuses_a_huge_grid_in_one_line(beam, tmp_path, piezo_error):
    out = tmp_path / "sw"
    line = piezo_error(["sweep", str(beam), "--vary", "pair1.position=0:0.08:10000",
                                    "--vary", "pair1.length=0.01:0.02:10000", "--out", str(out)])
    assert line.startswith("piezo: error: --vary: 1e+08 points would need about 381 GiB")
    assert not out.exists()


def _empty_recording(path: Path) -> Path:
    setup = TestSetup(channels=(ChannelInfo("f", "V", role="reference"),
                                ChannelInfo("pair1_sensor", "V", role="response"),
                                ChannelInfo("pair2_sensor", "V", role="response")))
    with RecordingWriter(path, setup) as rec:
        rec.time_group("run1", ["f", "pair1_sensor", "pair2_sensor"], fs=1000.0)
    return path


def test_a_recording_of_0_samples_is_named_not_a_numpy_error(tmp_path, model_file, piezo_error):
    from ident.fe.model import StructuralModel

    rec = _empty_recording(tmp_path / "empty.mcap")
    with pytest.raises(InputError, match="references: no samples"):
        free_decay_segments(np.zeros((0, 1)), 1000.0)
    with pytest.raises(InputError, match="time group 'run1' has 0 samples"):
        innovations_from_recording(StructuralModel.load(model_file), rec,
                                   sensors=["pair1_sensor", "pair2_sensor"], references=["f"],
                                   snr_db=40.0)
    line = piezo_error(["validate", str(model_file), str(rec), "--snr-db", "40",
                                    "--references", "f", "--out", str(tmp_path / "v")])
    assert "has 0 samples" in line and "zero-size" not in line


def test_validate_snr_beyond_double_precision_is_explained(data_dir, tmp_path, piezo_error):
    # already right before issue 14 (no 'V must be positive definite'): a regression test
    line = piezo_error([
        "validate", str(data_dir / "recording" / "truth_model.npz"),
        str(data_dir / "recording" / "paper_beam_test.mcap"), "--snr-db", "1e12",
        "--out", str(tmp_path / "v")])
    assert "underflows double precision" in line and "positive definite" not in line

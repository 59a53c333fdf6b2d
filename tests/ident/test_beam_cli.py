"""``piezo beam``: summary, model file, and bad descriptions that write nothing."""

from __future__ import annotations

import re
import shutil
import tomllib

import numpy as np
import pytest
import scipy.linalg

from design.cli import main
from ident.fe.beam import build_model
from ident.fe.description import load_description
from ident.fe.model import StructuralModel


def _toml(value) -> str:
    """A minimal TOML writer for the test's edited descriptions (tables, arrays, scalars)."""
    def scalar(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, list):
            return "[" + ", ".join(scalar(x) for x in v) + "]"
        return repr(v)

    lines: list[str] = []

    def table(d, prefix):
        for k, v in d.items():
            if not isinstance(v, dict) and not (isinstance(v, list) and v and
                                                isinstance(v[0], dict)):
                lines.append(f'"{k}" = {scalar(v)}')
        for k, v in d.items():
            name = f'{prefix}"{k}"'
            if isinstance(v, dict):
                lines.append(f"[{name}]")
                table(v, name + ".")
            elif isinstance(v, list) and v and isinstance(v[0], dict):
                for item in v:
                    lines.append(f"[[{name}]]")
                    table(item, name + ".")

    table(value, "")
    return "\n".join(lines) + "\n"


@pytest.fixture
def paper_file(data_dir, tmp_path):
    path = tmp_path / "paper_beam.toml"
    shutil.copyfile(data_dir / "beam" / "paper_beam.toml", path)
    return path


def test_summary_and_model_file(paper_file, tmp_path, capsys):
    out = tmp_path / "model.npz"
    assert main(["beam", str(paper_file), "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "5 elements, 6 nodes" in text
    assert "DOFs: 10 physical (free), 5 in the model (guyan: theta_1" in text
    assert "pair1" in text and "pair2" in text and "409.355" in text
    assert "omega [rad/s]" in text and "f [Hz]" in text
    assert f"wrote {out}" in text
    model = StructuralModel.load(out)
    # the file holds exactly what build_model gives (bit for bit, provenance included)
    assert model.equals(build_model(load_description(paper_file)))
    omega = float(text.split("frequencies:")[1].split("\n")[2].split()[1])
    lam = scipy.linalg.eigh(model.K, model.M, eigvals_only=True)
    assert omega == pytest.approx(np.sqrt(lam[0]), rel=1e-5)  # printed to 6 digits
    # written atomically: no temporary file left beside it
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.npz", "paper_beam.toml"]


def test_summary_without_output_writes_nothing(paper_file, tmp_path, capsys):
    assert main(["beam", str(paper_file), "--reduction", "none", "--frequencies", "3"]) == 0
    text = capsys.readouterr().out
    assert "10 in the model (none: w_1, theta_1" in text and "wrote" not in text
    assert [p.name for p in tmp_path.iterdir()] == ["paper_beam.toml"]


BAD = [
    (lambda d: d.update(colour="red"), r"colour: unknown key"),
    (lambda d: d["patches"][1].update(position=0.045), r"patches\[1\]: overlaps patches\[0\]"),
    (lambda d: d["patches"][1].update(position=0.2), r"patches\[1\]: patch off the beam"),
    (lambda d: d["segments"][0].update(width=-0.0165), r"segments\[0\]\.width: must be positive"),
    (lambda d: d["materials"]["G-1195"].pop("g31"), r"materials\.G-1195\.g31: missing"),
    (lambda d: d.update(boundary={"left": {"type": "free"}, "right": {"type": "free"}}),
     r"boundary: the structure has rigid-body modes"),
]


@pytest.mark.parametrize(("edit", "match"), BAD, ids=[m for _, m in BAD])
def test_bad_description_one_line_error_and_nothing_written(
    data_dir, tmp_path, capsys, edit, match
):
    with open(data_dir / "beam" / "paper_beam.toml", "rb") as fh:
        raw = tomllib.load(fh)
    edit(raw)
    path = tmp_path / "bad.toml"
    path.write_text(_toml(raw), encoding="utf-8")
    out = tmp_path / "model.npz"
    out.write_bytes(b"previous model")  # an existing output stays as it was
    assert main(["beam", str(path), "-o", str(out)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    err = captured.err.strip().splitlines()
    assert len(err) == 1
    assert err[0].startswith("piezo: error: bad.toml: ")
    assert re.search(match, err[0]), err[0]
    assert out.read_bytes() == b"previous model"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml", "model.npz"]


def test_toml_writer_round_trips_the_paper_file(data_dir):
    with open(data_dir / "beam" / "paper_beam.toml", "rb") as fh:
        raw = tomllib.load(fh)
    assert tomllib.loads(_toml(raw)) == raw


def test_a_mass_out_of_scale_is_one_line_about_the_mass_matrix(data_dir, tmp_path, capsys):
    """A 1e16 kg tip mass on a 60 g beam: M is not definite in double precision, and eigh's
    LinAlgError becomes a NumericalError saying so (exit 2, not an internal error)."""
    with open(data_dir / "beam" / "paper_beam.toml", "rb") as fh:
        raw = tomllib.load(fh)
    raw["point_masses"] = [{"name": "anvil", "position": 0.2286, "mass": 1e16}]
    path = tmp_path / "anvil.toml"
    path.write_text(_toml(raw), encoding="utf-8")
    assert main(["beam", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("piezo: error: the mass matrix M is not positive definite to "
                             "working precision")
    assert "its eigenvalues span" in err[0] and "mass, inertia or density" in err[0]

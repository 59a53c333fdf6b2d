"""The project as a user gets it: built as a wheel, installed into a fresh virtual environment,
run from a directory that is not the checkout.

The wheel is built (``pip wheel --no-deps``, with build isolation: setuptools comes from the
package index or pip's cache) from a copy of the checkout, so no ``build/`` left in the checkout
can leak into it. The fresh environment gets the project only from the wheel; its dependencies
are this interpreter's site-packages, appended to its path by a ``.pth`` file (a path line,
whose own ``.pth`` files, e.g. an editable install of the checkout, are not executed). Entries
of ``sys.path`` are searched in order, so the wheel's ``ident`` and ``design`` come first; the
test checks that they are the ones imported.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

from ident.foundation.provenance import file_sha256

REPO = Path(__file__).resolve().parents[1]
_TOP_LEVEL_SKIP = {".git", ".venv", "build", "dist", "out", "out-paper"}
_SKIP = {"__pycache__", ".pytest_cache", ".ruff_cache", ".mypy_cache"}
TIMEOUT = 600  # s, per command; the whole test takes 40-60 s


def _ignore(folder: str, names: list[str]) -> set[str]:
    top = Path(folder).resolve() == REPO
    return {
        n for n in names
        if n in _SKIP or n.endswith(".egg-info") or (top and n in _TOP_LEVEL_SKIP)
    }


def _run(args: list[str | Path], cwd: Path, env: dict[str, str]) -> str:
    done = subprocess.run(
        [str(a) for a in args], cwd=cwd, env=env, capture_output=True, text=True,
        timeout=TIMEOUT, check=False,
    )
    assert done.returncode == 0, f"{args}\nstdout:\n{done.stdout}\nstderr:\n{done.stderr}"
    return done.stdout


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(venv, env, cwd): a fresh venv with the wheel installed, an environment without the
    checkout on PYTHONPATH, and an empty working directory outside the checkout."""
    base = tmp_path_factory.mktemp("install")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env.update(MPLBACKEND="Agg", PIP_DISABLE_PIP_VERSION_CHECK="1")

    source = base / "source"
    shutil.copytree(REPO, source, ignore=_ignore)
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", base / "dist",
          source], cwd=base, env=env)
    (wheel,) = (base / "dist").glob("piezo_vibration-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "ident/foundation/_data/recording/paper_beam_test.mcap" in names
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
    assert not any(n.endswith("generate.py") for n in names)  # a checkout script, not shipped

    venv = base / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", venv], cwd=base, env=env)
    python = venv / "bin" / "python"
    _run([sys.executable, "-m", "pip", "--python", python, "install", "--no-deps", "-q",
          wheel], cwd=base, env=env)
    venv_site = Path(_run([python, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                          cwd=base, env=env).strip())
    deps = dict.fromkeys(sysconfig.get_paths()[k] for k in ("purelib", "platlib"))
    (venv_site / "zz_piezo_test_dependencies.pth").write_text("\n".join(deps) + "\n")

    cwd = base / "elsewhere"
    cwd.mkdir()
    return venv, env, cwd


def _data(venv: Path, env: dict[str, str], cwd: Path) -> dict[str, Path]:
    """Where the installed packages and their data are, as the fresh venv sees them."""
    code = ("import json, ident, design; from ident.foundation.resources import data_path; "
            "print(json.dumps({'ident': ident.__file__, 'design': design.__file__, "
            "'data': str(data_path())}))")
    return {k: Path(v) for k, v in json.loads(_run([venv / "bin" / "python", "-c", code],
                                                   cwd=cwd, env=env)).items()}


@pytest.mark.slow
def test_installed_package_is_the_wheel(installed):
    venv, env, cwd = installed
    where = _data(venv, env, cwd)
    for name in ("ident", "design", "data"):
        assert where[name].resolve().is_relative_to(venv.resolve()), (name, where[name])
        assert not where[name].resolve().is_relative_to(REPO), (name, where[name])
    # the wheel's data are the checkout's data/, file for file and bit for bit
    shipped = sorted(p.relative_to(where["data"]) for p in where["data"].rglob("*") if p.is_file())
    source = sorted(p.relative_to(REPO / "data") for p in (REPO / "data").rglob("*")
                    if p.is_file() and p.name != "generate.py" and "__pycache__" not in p.parts)
    assert shipped == source
    for rel in shipped:
        assert file_sha256(where["data"] / rel) == file_sha256(REPO / "data" / rel), rel


@pytest.mark.slow
def test_installed_reproduce_and_run(installed):
    venv, env, cwd = installed
    piezo = venv / "bin" / "piezo"
    data = _data(venv, env, cwd)["data"]

    # piezo reproduce: the paper's tables from the shipped data, with no path given
    _run([piezo, "reproduce", "--out", "out-paper"], cwd=cwd, env=env)
    for name in ("table4.csv", "table5.csv", "table6.csv", "table7.csv", "fig5.png",
                 "provenance.json"):
        assert (cwd / "out-paper" / name).is_file(), name

    # piezo run: README's quick start, on the shipped recording and beam of the installation
    _run([piezo, "run", data / "recording" / "paper_beam_test.mcap",
          "--beam", data / "beam" / "paper_beam.toml", "--fmin", "10", "--fmax", "3900",
          "--out", "out"], cwd=cwd, env=env)
    for name in ("identified_model.npz", "gains.csv", "damping.csv", "table6.csv", "report.md",
                 "run.json"):
        assert (cwd / "out" / name).is_file(), name
    # the default design file is the shipped one, read from the installation
    record = (cwd / "out" / "run.json").read_text()
    assert file_sha256(REPO / "data" / "design" / "paper_cases.toml") in record
    assert file_sha256(REPO / "data" / "recording" / "paper_beam_test.mcap") in record

"""The import contract of the command line: a command pays only for what it uses.

``piezo --help`` imports no numerical package, ``piezo beam`` the FE model's (numpy, scipy)
but not the recording, table, plotting, filtering or cluster stacks, and no plotting module
imports matplotlib before it draws. Each check runs in a fresh interpreter.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

import ident.cli
import ident.fe.beam
from ident.foundation.text import text_table

HEAVY = ("pandas", "matplotlib", "mcap", "pyuff", "filterpy", "dask", "distributed", "tqdm",
         "scipy.signal", "scipy.stats", "scipy.optimize")

_RUN = """
import json, sys
from design.cli import main
try:
    main(sys.argv[1:])
except SystemExit:
    pass
print(json.dumps(sorted(sys.modules)))
"""


def _modules_after(*argv: str, cwd=None) -> set[str]:
    proc = subprocess.run([sys.executable, "-c", _RUN, *argv], capture_output=True, text=True,
                          check=True, cwd=cwd)
    return set(json.loads(proc.stdout.strip().splitlines()[-1]))


def _loaded(modules: set[str], names) -> list[str]:
    return [n for n in names if n in modules]


def test_help_imports_no_numerical_package():
    modules = _modules_after("--help")
    assert _loaded(modules, ("numpy", "scipy", *HEAVY)) == []


def test_beam_imports_the_fe_model_only(data_dir, tmp_path):
    modules = _modules_after("beam", str(data_dir / "beam" / "paper_beam.toml"), "-o",
                             str(tmp_path / "m.npz"))
    assert {"numpy", "scipy.linalg", "ident.fe.beam"} <= modules
    assert _loaded(modules, HEAVY) == []
    assert (tmp_path / "m.npz").is_file()


def test_plotting_modules_import_matplotlib_only_to_draw():
    code = ("import sys, ident.modal.plots, design.analysis.plots, design.studies.sweep_plots, "
            "ident.foundation.figures; print('matplotlib' in sys.modules)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    assert proc.stdout.strip() == "False"


def test_the_cli_lists_the_reductions_of_the_fe_model():
    assert ident.cli.REDUCTIONS == ident.fe.beam.REDUCTIONS


@pytest.mark.parametrize("description", ["paper", "docs"])
def test_text_table_lays_out_as_pandas_to_string(data_dir, description):
    import re
    import tomllib

    from ident.fe.beam import PATCH_COLUMNS, build_fe, build_model, frequency_table, patch_table
    from ident.fe.description import load_description, parse_description

    if description == "paper":
        desc = load_description(data_dir / "beam" / "paper_beam.toml")
    else:  # a sensor-only and an actuator-only patch: NaN constants
        text = (data_dir.parent / "docs" / "beam-description.md").read_text(encoding="utf-8")
        block = re.search(r"```toml\n(.*?)```", text, re.S).group(1)
        desc = parse_description(tomllib.loads(block), source="docs")
    fe = build_fe(desc)
    fmt = lambda v: f"{v:.6g}"  # noqa: E731
    rows = [[r[c] for c in PATCH_COLUMNS] for r in ident.fe.beam.patch_rows(fe)]
    assert text_table(PATCH_COLUMNS, rows, float_format=fmt) == patch_table(fe).to_string(
        index=False, float_format=fmt)
    freqs = frequency_table(build_model(desc, reduction="none"), n_modes=8)
    rows = [[int(m), w, f] for m, w, f in freqs.itertuples(index=False)]
    assert text_table(list(freqs.columns), rows, float_format=fmt) == freqs.to_string(
        index=False, float_format=fmt)


def test_text_table_mixed_columns_as_pandas():
    import pandas as pd

    frame = pd.DataFrame({"name": ["a", "a much longer name"], "x [m]": [1.5, float("nan")],
                          "k": [float("nan"), -2e-9], "n": [1, 22], "nodes": ["1-2", "10-11"]})
    fmt = lambda v: f"{v:.6g}"  # noqa: E731
    rows = [list(r) for r in frame.astype(object).itertuples(index=False)]
    assert text_table(list(frame.columns), rows, float_format=fmt) == frame.to_string(
        index=False, float_format=fmt)

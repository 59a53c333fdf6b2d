"""Design files: parsing, sizing against a model, and the errors that name the key."""

from __future__ import annotations

import numpy as np
import pytest

from design.studies.cases import (
    DesignFileError,
    default_design_file,
    load_design_file,
    parse_design,
    resolve_case,
)
from design.studies.paper import load_paper_example


def test_shipped_design_is_the_papers_table3():
    design = load_design_file(default_design_file())
    ex = load_paper_example()
    cases = {c.name: resolve_case(c, 10, 2, 2) for c in design.cases}
    for name, key in (("Q(a)", "a"), ("Q(b)", "b"), ("Q(c)", "c")):
        assert np.array_equal(cases[name].Q, ex.Q[key])
        assert np.array_equal(cases[name].R, np.eye(2))
        assert np.array_equal(cases[name].X0, np.eye(10))
    assert np.array_equal(cases["G_p(a)"].penalty, [[0, 1e17], [1e17, 0]])
    assert np.array_equal(cases["G_d(a)"].structure, np.eye(2, dtype=bool))
    assert design.sha256 is not None and len(design.sha256) == 64


GOOD = {"version": 1, "cases": [{"name": "a", "Q": "identity"}]}


@pytest.mark.parametrize(
    ("raw", "match"),
    [
        ({**GOOD, "version": 2}, "version: must be 1"),
        ({**GOOD, "colour": 1}, "colour: unknown key"),
        ({"version": 1, "cases": []}, "cases: must be a non-empty array"),
        ({"version": 1, "cases": [{"Q": 1.0}]}, r"cases\[0\].name: missing"),
        ({"version": 1, "cases": [{"name": "a"}]}, r"cases\[0\].Q: missing"),
        ({"version": 1, "cases": [{"name": "a", "Q": 1, "Rr": 1}]}, r"cases\[0\].Rr: unknown"),
        ({"version": 1, "cases": [{"name": "a", "Q": 1}, {"name": "a", "Q": 1}]},
         "duplicate case name"),
        ({"version": 1, "cases": [{"name": "a", "Q": "eye"}]}, r"cases\[0\].Q: must be"),
        ({"version": 1, "cases": [{"name": "a", "Q": 1, "method": "newt"}]},
         r"cases\[0\].method: must be one of 'newton', 'moerder-calise', got 'newt'"),
        ({"version": 1, "cases": [{"name": "a", "Q": 1, "structure": "upper"}]},
         r"cases\[0\].structure: must be 'full', 'diagonal'"),
        ({**GOOD, "duration": -1}, "duration: must be positive, got -1"),
        ({**GOOD, "duration": float("inf")}, "duration: must be finite, got inf"),
        ({**GOOD, "tip_deflection": "1 mm"}, "tip_deflection: must be a number, got str"),
        ({"cases": GOOD["cases"]}, "version: missing"),
        ({**GOOD, "cases": [1.0]}, r"cases\[0\]: must be a table, got float"),
        ({**GOOD, "defaults": []}, "defaults: must be a table, got list"),
        ({"version": 1, "cases": [{"name": "no control", "Q": 1}]},
         r"cases\[0\].name: 'no control' is reserved"),
        ({**GOOD, "defaults": {"Q": 1}}, "defaults.Q: unknown key"),
    ],
)
def test_bad_design_names_the_key(raw, match):
    with pytest.raises(DesignFileError, match=match):
        parse_design(raw, source="d.toml")


def test_sizes_are_checked_against_the_model():
    design = parse_design({"version": 1, "cases": [{"name": "a", "Q": [1.0, 2.0]}]},
                          source="d.toml")
    match = r"case 'a'.Q: diagonal has 2 entries, the model needs 4"
    with pytest.raises(DesignFileError, match=match):
        resolve_case(design.cases[0], 4, 1, 1, source="d.toml")
    design = parse_design({"version": 1, "cases": [
        {"name": "b", "Q": 1.0, "structure": [[True, False]]}]})
    with pytest.raises(DesignFileError, match=r"structure: is \(1, 2\), the gain is \(2, 2\)"):
        resolve_case(design.cases[0], 4, 2, 2)


def test_missing_and_broken_files(tmp_path):
    with pytest.raises(DesignFileError, match="cannot read the design file: it does not exist"):
        load_design_file(tmp_path / "none.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("version = \n")
    with pytest.raises(DesignFileError, match=r"bad\.toml: not a valid TOML file"):
        load_design_file(bad)

"""Shipped data files: found in the checkout the imported code belongs to (the wheel case is
tests/test_install.py)."""

from __future__ import annotations

import pytest

from ident.foundation.resources import data_path


def test_data_path_is_the_checkouts_data(data_dir):
    assert data_path() == data_dir
    assert data_path("recording", "paper_beam_test.mcap") == (
        data_dir / "recording" / "paper_beam_test.mcap"
    )
    assert data_path("paper").is_dir()


def test_defaults_use_the_shipped_data(data_dir):
    from design.studies.cases import default_design_file
    from design.studies.paper import default_data_dir
    from design.studies.reproduce import default_beam_description

    assert default_data_dir() == data_dir / "paper"
    assert default_design_file() == data_dir / "design" / "paper_cases.toml"
    assert default_beam_description() == data_dir / "beam" / "paper_beam.toml"


def test_missing_data_file_is_named():
    with pytest.raises(FileNotFoundError, match=r"data/paper/no_such_table\.csv is missing"):
        data_path("paper", "no_such_table.csv")

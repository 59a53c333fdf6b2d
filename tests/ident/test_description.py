"""The beam description: the shipped files parse, and every kind of bad input names its key."""

from __future__ import annotations

import copy
import re
import tomllib

import pytest

from ident.fe.description import DescriptionError, load_description, parse_description


@pytest.fixture(scope="module")
def paper(data_dir):
    return load_description(data_dir / "beam" / "paper_beam.toml")


def test_paper_beam_description(paper, data_dir):
    # the paper's "Numerical Results": 22.86 cm cantilever, 1.65 x 0.44 cm, patches 1.91 and
    # 3.96 cm x 1.65 cm x 0.0254 cm of G-1195, collocated pairs
    assert paper.length == 0.2286
    seg = paper.segments[0]
    assert (seg.width, seg.thickness) == (0.0165, 0.0044)
    assert (paper.left.type, paper.right.type) == ("clamped", "free")
    assert [p.length for p in paper.patches] == [0.0191, 0.0396]
    assert all(p.role == "pair" and p.width == 0.0165 and p.thickness == 0.000254
               for p in paper.patches)
    assert all(p.feedback_resistance == 1.0e6 for p in paper.patches)
    assert paper.options.include_patch_mass is False
    assert paper.options.include_patch_stiffness is False
    assert len(paper.sha256) == 64
    # the G-1195 constants are Table 1's, as in data/paper/table1_piezo.toml
    with open(data_dir / "paper" / "table1_piezo.toml", "rb") as fh:
        table1 = tomllib.load(fh)["G-1195"]
    mat = paper.patches[0].material
    assert {k: getattr(mat, k) for k in table1} == table1


def test_documented_example_parses(data_dir):
    text = (data_dir.parent / "docs" / "beam-description.md").read_text(encoding="utf-8")
    block = re.search(r"```toml\n(.*?)```", text, re.S).group(1)
    d = parse_description(tomllib.loads(block), source="docs example")
    assert [p.role for p in d.patches] == ["pair", "actuator", "sensor"]
    assert len(d.segments) == 2 and d.segments[1].material.modulus == 70.0e9
    assert d.right.translational_stiffness == 500.0
    assert [m.name for m in d.point_masses] == ["tip mass", "accelerometer"]
    assert d.damping.model == "rayleigh"
    assert [p.name for p in d.sensors] == ["pair1", "sens2"]
    assert [p.name for p in d.actuators] == ["pair1", "act2"]


def test_to_dict_round_trip_and_input_untouched(paper):
    raw = paper.to_dict()
    before = copy.deepcopy(raw)
    again = parse_description(raw)
    assert raw == before
    assert again.patches == paper.patches and again.segments == paper.segments
    raw["patches"][0]["position"] = 0.05  # editing the copy does not touch the description
    assert paper.patches[0].start == 0.0381


def _set(path, value):
    """An edit of the paper's mapping: set (or, with value None, delete) a key path."""
    def edit(d):
        *parents, last = path
        for p in parents:
            d = d[p]
        if value is None:
            del d[last]
        else:
            d[last] = value
    return edit


BAD = [
    (_set(["colour"], "red"), r"colour: unknown key"),
    (_set(["patches", 1, "lenght"], 0.01), r"patches\[1\]\.lenght: unknown key"),
    (_set(["boundary", "left", "stiffness"], 1.0), r"boundary\.left\.stiffness: unknown key"),
    (_set(["materials", "G-1195", "d33"], 1.0), r"materials\.G-1195\.d33: unknown key"),
    (_set(["patches", 1, "position"], 0.045), r"patches\[1\]: overlaps patches\[0\]"),
    (_set(["patches", 1, "position"], 0.20), r"patches\[1\]: patch off the beam"),
    (_set(["patches", 0, "position"], -0.01), r"patches\[0\]\.position: must be >= 0"),
    (_set(["patches", 1, "length"], -0.01), r"patches\[1\]\.length: must be positive"),
    (_set(["patches", 0, "width"], 0.02), r"patches\[0\]\.width: .* exceeds the beam width"),
    (_set(["segments", 0, "thickness"], 0.0), r"segments\[0\]\.thickness: must be positive"),
    (_set(["segments", 0, "length"], "22.86 cm"), r"segments\[0\]\.length: must be a number"),
    (_set(["segments", 0, "width"], True), r"segments\[0\]\.width: must be a number"),
    (_set(["materials", "G-1195", "d31"], None), r"materials\.G-1195\.d31: missing"),
    (_set(["materials", "G-1195", "permittivity"], None),
     r"materials\.G-1195\.permittivity: missing \(needed by patches\[0\]\.material\)"),
    (_set(["materials", "aluminum-6061-T6", "density"], None),
     r"materials\.aluminum-6061-T6\.density: missing"),
    (_set(["patches", 0, "material"], "PZT-5A"), r"patches\[0\]\.material: unknown material"),
    (_set(["segments", 0, "modulus"], 70e9), r"segments\[0\]\.modulus: give either material"),
    (_set(["patches", 0, "role"], "both"), r"patches\[0\]\.role: must be one of"),
    (_set(["patches", 0, "surface"], "side"), r"patches\[0\]\.surface: must be one of"),
    (_set(["patches", 0, "polarity"], 2), r"patches\[0\]\.polarity: must be 1 or -1"),
    (_set(["patches", 0, "feedback_resistance"], None),
     r"patches\[0\]\.feedback_resistance: missing"),
    (_set(["patches", 1, "name"], "pair1"), r"patches\[1\]\.name: 'pair1' is already used"),
    (_set(["boundary", "right"], None), r"boundary\.right: missing"),
    (_set(["boundary", "left", "type"], "welded"), r"boundary\.left\.type: must be one of"),
    (_set(["boundary", "right"], {"type": "spring"}), r"boundary\.right: type = 'spring' needs"),
    (_set(["boundary", "left"], {"type": "clamped", "rotational_stiffness": 1.0}),
     r"boundary\.left\.rotational_stiffness: not allowed for type = 'clamped'"),
    (_set(["segments"], []), r"segments: needs at least one"),
    (_set(["patches", 0, "length"], 1e-12), r"patches\[0\]\.length: 1e-12 m is too short"),
    (_set(["materials", "G-1195", "description"], 3), r"materials\.G-1195\.description: must"),
    (_set(["version"], 2), r"version: must be 1"),
    (_set(["point_masses"], [{"position": 0.3, "mass": 0.01}]),
     r"point_masses\[0\]\.position: off the beam"),
    (_set(["point_masses"], [{"position": 0.2, "mass": 0.0}]),
     r"point_masses\[0\]\.mass: must be positive"),
    (_set(["measurement_points"], [{"name": "tip", "position": 0.2}]),
     r"measurement_points\[0\]\.name: 'tip' is reserved"),
    (_set(["mesh"], {"max_element_length": -1.0}), r"mesh\.max_element_length: must be positive"),
    (_set(["damping"], {"model": "modal", "alpha": 1.0}), r"damping\.alpha: not used by"),
    (_set(["damping"], {"model": "modal", "ratios": [0.01, -0.1]}),
     r"damping\.ratios\[1\]: must be >= 0"),
]


@pytest.mark.parametrize(("edit", "match"), BAD, ids=[m for _, m in BAD])
def test_bad_description_names_the_key(paper, edit, match):
    raw = paper.to_dict()
    edit(raw)
    with pytest.raises(DescriptionError, match=r"^beam\.toml: " + match):
        parse_description(raw, source="beam.toml")


def test_pair_and_single_patches_on_opposite_surfaces_may_share_x(paper):
    raw = paper.to_dict()
    single = dict(raw["patches"][0], name="extra", role="sensor", surface="bottom")
    raw["patches"].append(single)
    with pytest.raises(DescriptionError, match=r"patches\[2\]: overlaps patches\[0\]"):
        parse_description(raw)  # a pair occupies both surfaces
    raw["patches"][0]["role"] = "sensor"  # now top only: a bottom sensor beside it is fine
    d = parse_description(raw)
    assert [p.surface for p in d.patches] == ["top", "top", "bottom"]


def test_touching_patches_are_not_overlapping(paper):
    raw = paper.to_dict()
    raw["patches"][1]["position"] = 0.0381 + 0.0191
    d = parse_description(raw)
    assert d.patches[1].start == pytest.approx(d.patches[0].end)


def test_file_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[segments\nlength = 1", encoding="utf-8")
    with pytest.raises(DescriptionError, match=r"bad\.toml: not a valid TOML file"):
        load_description(bad)
    with pytest.raises(DescriptionError, match=r"cannot read the beam description"):
        load_description(tmp_path / "missing.toml")

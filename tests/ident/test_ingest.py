"""Ingest: several lab files into one recording, channel maps, atomicity, bounded memory."""

from __future__ import annotations

import csv
import hashlib
import json
import tracemalloc

import numpy as np
import pytest

from ident.recording.ingest import detect_format, ingest, load_channel_map
from ident.recording.reader import Recording
from ident.recording.uff import write_uff58

FS = 2048.0


def _csv(path, n=3000, seed=0, header="time [s],force [N],acc1 [m/s^2]"):
    rng = np.random.default_rng(seed)
    data = rng.standard_normal((n, header.count(",")))
    t = np.arange(n) / FS
    lines = ["# structure: cantilever", "# operator: lab", "# sample_rate: 2048", header]
    lines += [",".join([f"{t[k]:.9f}"] + [repr(float(v)) for v in data[k]]) for k in range(n)]
    path.write_text("\n".join(lines) + "\n")
    return data


def _uff(path, n=2000, seed=1, names=("v1", "v2")):
    rng = np.random.default_rng(seed)
    data = rng.standard_normal((n, len(names))).astype(np.float32)
    with open(path, "wb") as fh:
        for i, name in enumerate(names):
            header = {"func_type": 1, "id1": name, "rsp_node": i + 5, "rsp_dir": 2,
                      "ordinate_spec_data_type": 11, "ordinate_axis_units_lab": "m/s",
                      "abscissa_spec_data_type": 17, "abscissa_axis_units_lab": "s"}
            write_uff58(fh, header, iter([data[:, i:i + 1]]), n_points=n, binary=True,
                        double=False, dx=1 / FS)
    return data


def test_csv_and_uff_into_one_recording(tmp_path):
    csv_data = _csv(tmp_path / "hammer run.csv")
    uff_data = _uff(tmp_path / "laser.uff")
    out = ingest([tmp_path / "hammer run.csv", tmp_path / "laser.uff"], tmp_path / "rec.mcap",
                 setup={"date": "2024-05-02"}, dtype="float32")
    with Recording(out) as rec:
        assert set(rec.groups) == {"hammer_run", "laser"}
        csv_back = rec.read_time("hammer_run")
        assert csv_back.data.dtype == np.float32
        assert np.array_equal(csv_back.data, csv_data.astype(np.float32))
        assert rec.read_time("laser").data.tobytes() == uff_data.tobytes()
        s = rec.setup
        assert s.structure == "cantilever" and s.operator == "lab" and s.date == "2024-05-02"
        assert s.channel("force").role == "reference" and s.channel("v2").dof == "6+Y"
        assert rec.group("laser").fs == FS and rec.group("hammer_run").fs == FS
        for name in ("hammer run.csv", "laser.uff"):
            digest = hashlib.sha256((tmp_path / name).read_bytes()).hexdigest()
            assert rec.attachment(name).sha256 == digest == rec.attachment_sha256(name)
        assert rec.provenance["inputs"] == ["hammer run.csv", "laser.uff"]


@pytest.mark.parametrize("fmt", ["json", "csv"])
def test_channel_map_overrides_the_files(tmp_path, fmt):
    _csv(tmp_path / "a.csv")
    entries = [
        {"name": "force", "unit": "N", "role": "reference", "location": "3", "direction": "-Z",
         "sensitivity": 2.25, "sensitivity_unit": "mV/N"},
        {"name": "acc1", "unit": "m/s^2", "location": "7", "direction": "+Z", "dof": "tip"},
    ]
    cmap = tmp_path / f"map.{fmt}"
    if fmt == "json":
        cmap.write_text(json.dumps(entries))
    else:  # one row per channel, empty cells for the fields a channel does not set
        keys = list(dict.fromkeys(k for e in entries for k in e))
        with open(cmap, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=keys)
            writer.writeheader()
            writer.writerows(entries)
    out = ingest([tmp_path / "a.csv"], tmp_path / "rec.mcap", channel_map=cmap)
    with Recording(out) as rec:
        assert rec.setup.channel("force").dof == "3-Z"
        assert rec.setup.channel("force").sensitivity == 2.25
        assert rec.setup.channel("acc1").dof == "tip"
    assert [c.name for c in load_channel_map(cmap)] == ["force", "acc1"]


def _bad_map(tmp_path, entries):
    path = tmp_path / "map.json"
    path.write_text(json.dumps(entries))
    return path


@pytest.mark.parametrize(
    ("entries", "match"),
    [
        ([{"name": "force", "unit": "N"}], r"channel map does not match the data: channels in "
         r"the data but not in the map: \['acc1'\]"),
        ([{"name": "force", "unit": "N"}, {"name": "acc1", "unit": "m/s^2"},
          {"name": "acc9", "unit": "g"}], r"in the map but not in the data: \['acc9'\]"),
        ([{"name": "force", "unit": "N"}, {"name": "acc1", "unit": "g"}],
         "channel 'acc1' is in 'm/s\\^2' in a.csv, the map says 'g'"),
        ([{"name": "force", "unit": "N"}, {"name": "force", "unit": "N"}],
         "duplicate channel names"),
        ([{"name": "force", "unit": "N", "colour": "red"}], "unknown keys"),
        ([{"name": "force", "unit": "lbf"}], "unknown unit 'lbf'"),
    ],
)
def test_a_channel_map_that_does_not_match_is_refused(tmp_path, entries, match):
    _csv(tmp_path / "a.csv")
    out = tmp_path / "rec.mcap"
    with pytest.raises(ValueError, match=match):
        ingest([tmp_path / "a.csv"], out, channel_map=_bad_map(tmp_path, entries))
    assert not out.exists()


def test_a_failed_ingest_keeps_an_existing_output_and_the_inputs(tmp_path):
    _csv(tmp_path / "good.csv")
    bad = tmp_path / "bad.csv"
    _csv(bad)
    lines = bad.read_text().splitlines()
    lines[1000] = "x,1,2"  # a time stamp that is not a number
    bad.write_text("\n".join(lines) + "\n")
    before = bad.read_bytes()
    out = tmp_path / "rec.mcap"
    out.write_bytes(b"an older recording")
    with pytest.raises(ValueError, match=r"bad\.csv: corrupt time column"):
        ingest([tmp_path / "good.csv", bad], out)
    assert out.read_bytes() == b"an older recording" and bad.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv", "good.csv", "rec.mcap"]


def test_format_detection_and_argument_errors(tmp_path):
    _uff(tmp_path / "x.dat")
    assert detect_format(tmp_path / "x.dat") == "uff"
    (tmp_path / "y.bin").write_bytes(b"\x00\x01")
    with pytest.raises(ValueError, match="cannot tell the format"):
        ingest([tmp_path / "y.bin"], tmp_path / "r.mcap")
    with pytest.raises(ValueError, match="does not exist"):
        ingest([tmp_path / "missing.csv"], tmp_path / "r.mcap")
    with pytest.raises(ValueError, match="is one of the inputs"):
        ingest([tmp_path / "x.dat"], tmp_path / "x.dat")
    with pytest.raises(ValueError, match="dtype must be one of"):
        ingest([tmp_path / "x.dat"], tmp_path / "r.mcap", dtype="int16")


def _peak(fn) -> int:
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@pytest.mark.parametrize("kind", ["csv", "uff"])
def test_memory_is_bounded_by_chunks_not_the_file(tmp_path, kind):
    # the same ingest of a file 4 times larger needs no more memory: the peak is set by the
    # chunks (2000 rows), the 256 KiB blocks and the 1 MiB pieces in which the original is
    # attached (both files exceed 1 MiB), not by the file; 64 KiB allow for the index records
    small, large = tmp_path / f"small.{kind}", tmp_path / f"large.{kind}"
    if kind == "csv":
        _csv(small, n=25_000)
        _csv(large, n=100_000)
    else:
        _uff(small, n=150_000)
        _uff(large, n=600_000)
    peaks = [_peak(lambda p=p: ingest([p], tmp_path / f"{p.stem}.mcap", chunk_rows=2000))
             for p in (small, large)]
    assert small.stat().st_size > 1 << 20 and large.stat().st_size > 3.9 * small.stat().st_size
    assert peaks[1] < peaks[0] + 64 * 1024, peaks
    assert peaks[1] < 4 * 1024 * 1024, peaks

"""DAQ CSV exports: header, units, sample rate, chunked reading, bad files."""

from __future__ import annotations

import numpy as np
import pytest

from ident.foundation.units import UnitError
from ident.recording.daqcsv import iter_csv, read_csv_header

FS = 25600.0


def _csv(path, n=5000, *, header="time [s],force [N],acc1 [m/s^2],acc2 (g)", comments=(),
         fs=FS, t0=0.0, delimiter=",", time_fmt="%.7f", seed=0):
    rng = np.random.default_rng(seed)
    t = t0 + np.arange(n) / fs
    data = rng.standard_normal((n, header.count(delimiter)))
    lines = [f"# {c}" for c in comments] + [header]
    for k in range(n):
        fields = [time_fmt % t[k]] + [f"{v:.9g}" for v in data[k]]
        lines.append(delimiter.join(fields))
    path.write_text("\n".join(lines) + "\n")
    return path, data


def test_header_units_roles_and_rate(tmp_path):
    path, _ = _csv(tmp_path / "a.csv", comments=["structure: beam", "operator: lab"])
    lay = read_csv_header(path)
    assert [c.name for c in lay.channels] == ["force", "acc1", "acc2"]
    assert [c.unit for c in lay.channels] == ["N", "m/s^2", "g"]
    assert [c.role for c in lay.channels] == ["reference", "response", "response"]
    # 7 decimals of time at 25.6 kHz: the slope estimate is rounded to the exact rate
    assert lay.fs == FS and lay.fs_source == "estimated" and lay.t0 == 0.0
    assert lay.meta == {"structure": "beam", "operator": "lab"}
    with_comment, _ = _csv(tmp_path / "b.csv", comments=["sample_rate [Hz]: 25600"])
    assert read_csv_header(with_comment).fs_source == "comment"
    assert read_csv_header(path, fs=FS).fs_source == "argument"


def test_chunks_equal_a_direct_parse(tmp_path):
    path, _ = _csv(tmp_path / "a.csv", n=4321)
    lay = read_csv_header(path)
    got = np.vstack(list(iter_csv(lay, chunk_rows=1000)))
    # the reference: Python's correctly rounded float() of every field
    rows = path.read_text().splitlines()[1:]
    ref = np.array([[float(v) for v in r.split(",")[1:]] for r in rows])
    assert got.tobytes() == ref.tobytes()
    f32 = np.vstack(list(iter_csv(lay, chunk_rows=777, dtype=np.float32)))
    assert f32.dtype == np.float32 and np.array_equal(f32, ref.astype(np.float32))


def test_time_in_milliseconds_semicolons_and_negative_start(tmp_path):
    path, data = _csv(tmp_path / "a.csv", n=2000, header="t [ms];x [V]", delimiter=";",
                      fs=FS / 1000, t0=-10.0, time_fmt="%.6f")
    lay = read_csv_header(path)
    assert lay.delimiter == ";" and lay.fs == FS and lay.t0 == pytest.approx(-0.01, abs=1e-15)
    ref = np.array([[float(r.split(";")[1])] for r in path.read_text().splitlines()[1:]])
    assert np.vstack(list(iter_csv(lay))).tobytes() == ref.tobytes()
    assert np.allclose(ref[:, 0], data[:, 0], rtol=1e-8)  # 9 significant digits written


def _edit_line(path, line_no, new):
    lines = path.read_text().splitlines()
    lines[line_no] = new
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize(
    ("damage", "error", "match"),
    [
        (lambda p: _edit_line(p, 2000, ""), ValueError, "non-uniform time axis|NaN samples"),
        (lambda p: _edit_line(p, 3001, "0.1171875,1,,2"), ValueError,
         "NaN samples: line 3002, column 'acc1'"),
        (lambda p: _edit_line(p, 3001, "0.1171875,1,abc,2"), ValueError, "corrupt CSV"),
        (lambda p: _edit_line(p, 0, "time [s],force [N],acc1 [m/s^2],acc1 [g]"), ValueError,
         "duplicate channel names"),
        (lambda p: _edit_line(p, 0, "time [s],force [N],acc1 [furlong],acc2 [g]"), UnitError,
         "unknown unit 'furlong'"),
        (lambda p: _edit_line(p, 0, "time [s],force [N],acc1,acc2 [g]"), UnitError,
         "'acc1' has no unit"),
        (lambda p: _edit_line(p, 0, "time [min],force [N],acc1 [g],acc2 [g]"), UnitError,
         "must be in s, ms or us"),
        (lambda p: p.write_bytes(p.read_bytes()[:-30]), ValueError, "file truncated"),
        (lambda p: _edit_line(p, 3, "0.0000001,1,2,3"), ValueError, "does not increase"),
    ],
)
def test_bad_csv_is_named(tmp_path, damage, error, match):
    path, _ = _csv(tmp_path / "bad.csv")
    damage(path)
    with pytest.raises(error, match=match) as err:
        lay = read_csv_header(path)
        for _ in iter_csv(lay, chunk_rows=1000):
            pass
    assert "bad.csv" in str(err.value)


def test_a_missing_sample_breaks_the_time_axis(tmp_path):
    path, _ = _csv(tmp_path / "gap.csv", n=3000)
    lines = path.read_text().splitlines()
    del lines[2501]  # drop one sample: from there on every time is one interval late
    path.write_text("\n".join(lines) + "\n")
    lay = read_csv_header(path)
    with pytest.raises(ValueError, match="non-uniform time axis: at line 2502"):
        list(iter_csv(lay, chunk_rows=1000))

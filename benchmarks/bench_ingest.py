"""Benchmark: ingest of 8 channels x 25.6 kHz x 600 s float32 from DAQ CSV and UFF 58b.

Compares, in the same run and on the same array:

* ``np.save`` of the array (page cache only; and followed by ``fsync``) - the baselines;
* the MCAP write of the array through :class:`ident.recording.RecordingWriter` (atomic: a
  temporary file, ``fsync``, rename), and the same with ``fsync`` disabled (the writer's own
  cost), in chunks of the default size (1 MiB: what one damaged chunk can lose) and of
  ``--compare-chunk-size`` (default 4 MiB, the size before issue 14), and with the standard
  library's CRC-32 (no ``crc32_combine``: the blocks' own CRCs then cost a second pass);
* the whole ingest (parse + check + write + attach the original with its SHA-256) from a CSV
  file and from a UFF 58b file, each in a fresh subprocess whose peak resident memory is
  compared with that of the same subprocess ingesting a tiny file (the interpreter and
  libraries).

The input files are generated in a temporary folder and removed at the end.

Usage::

    python benchmarks/bench_ingest.py [--seconds 600] [--channels 8] [--fs 25600] [--repeat 3]
        [--compare-chunk-size 4194304]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import zlib
from pathlib import Path

import numpy as np
import pandas as pd

import ident.foundation.atomic
import ident.recording.mcap
from ident.recording.setup import ChannelInfo, TestSetup
from ident.recording.uff import write_uff58
from ident.recording.writer import CHUNK_SIZE, RecordingWriter

CHUNK = 1 << 16


def _signals(n: int, c: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = np.clip(rng.standard_normal((n, c)), -9.5, 9.5)
    return np.round(x, 6).astype(np.float32)  # what a 6-decimal CSV holds


def _write_csv(path: Path, data: np.ndarray, fs: float) -> None:
    """Fixed-width CSV written with vectorized digit arithmetic (np.savetxt would take minutes).

    Line: ``ttt.ttttttt`` (time, 7 decimals) then ``,sd.dddddd`` per channel.
    """
    n, c = data.shape
    header = "time [s]," + ",".join(f"ch{i + 1} [m/s^2]" for i in range(c)) + "\n"
    width = 11 + 10 * c + 1
    p10 = 10 ** np.arange(9, -1, -1, dtype=np.int64)
    p7 = 10 ** np.arange(6, -1, -1, dtype=np.int64)
    with open(path, "wb") as fh:
        fh.write(header.encode())
        for s in range(0, n, 1 << 20):
            k = np.arange(s, min(n, s + (1 << 20)))
            buf = np.empty((k.size, width), dtype=np.uint8)
            T = np.round(k * (1e7 / fs)).astype(np.int64)  # time in 1e-7 s
            digits = (T[:, None] // p10) % 10 + 48
            buf[:, 0:3] = digits[:, 0:3]
            buf[:, 3] = ord(".")
            buf[:, 4:11] = digits[:, 3:10]
            v = data[k].astype(np.float64)
            V = np.round(np.abs(v) * 1e6).astype(np.int64)
            for j in range(c):
                o = 11 + 10 * j
                buf[:, o] = ord(",")
                buf[:, o + 1] = np.where(v[:, j] < 0, ord("-"), ord("+"))
                d = (V[:, j, None] // p7) % 10 + 48
                buf[:, o + 2] = d[:, 0]
                buf[:, o + 3] = ord(".")
                buf[:, o + 4:o + 10] = d[:, 1:]
            buf[:, -1] = ord("\n")
            fh.write(buf.tobytes())


def _write_uff(path: Path, data: np.ndarray, fs: float) -> None:
    with open(path, "wb") as fh:
        for i in range(data.shape[1]):
            header = {"func_type": 1, "id1": f"ch{i + 1}", "rsp_node": i + 1, "rsp_dir": 3,
                      "ordinate_spec_data_type": 12, "ordinate_axis_units_lab": "m/s^2",
                      "abscissa_spec_data_type": 17, "abscissa_axis_units_lab": "s"}
            chunks = (data[s:s + CHUNK, i:i + 1] for s in range(0, data.shape[0], CHUNK))
            write_uff58(fh, header, chunks, n_points=data.shape[0], binary=True, double=False,
                        dx=1 / fs)


def _interleaved(variants: dict, folder: Path, repeat: int) -> dict[str, float]:
    """Best time of each ``fn(path)``, the variants interleaved round by round.

    Every run writes a new file, after ``os.sync()`` and with the previous files removed
    (untimed): dirty pages left by one run would otherwise throttle the next one, and
    replacing an existing file drops its cached pages inside the timed write.
    """
    best = dict.fromkeys(variants, np.inf)
    for k in range(repeat):
        for name, fn in variants.items():
            path = folder / f"run{k}.out"
            os.sync()
            t = time.perf_counter()
            fn(path)
            best[name] = min(best[name], time.perf_counter() - t)
            path.unlink()
    os.sync()
    return best


def _np_save(path: Path, data: np.ndarray, sync: bool) -> None:
    with open(path, "wb") as fh:
        np.save(fh, data)
        if sync:
            fh.flush()
            os.fsync(fh.fileno())


def _mcap_write(path: Path, data: np.ndarray, fs: float, chunk_size: int = CHUNK_SIZE) -> None:
    names = [f"ch{i + 1}" for i in range(data.shape[1])]
    setup = TestSetup(channels=tuple(ChannelInfo(n, "m/s^2") for n in names))
    with RecordingWriter(path, setup, chunk_size=chunk_size) as rec:
        g = rec.time_group("run1", names, fs, dtype="float32")
        for s in range(0, data.shape[0], CHUNK):
            g.write(data[s:s + CHUNK])


_CHILD = """
import json, sys, time, tracemalloc
from ident.recording.ingest import ingest
src, out, trace = sys.argv[1], sys.argv[2], sys.argv[3] == "trace"
if trace:
    tracemalloc.start()
t = time.perf_counter()
ingest([src], out, dtype="float32")
el = time.perf_counter() - t
peak = tracemalloc.get_traced_memory()[1] if trace else 0
# VmHWM: the resident high-water mark of this address space (ru_maxrss would carry the
# parent's over fork and exec)
hwm = next(int(line.split()[1]) for line in open("/proc/self/status")
           if line.startswith("VmHWM:"))
print(json.dumps({"seconds": el, "traced_peak": peak, "maxrss_kib": hwm}))
"""


def _child(src: Path, out: Path, *, trace: bool = False) -> dict:
    """Ingest in a fresh interpreter: its time, resident-set high-water mark and, with
    ``trace``, the peak of the Python and numpy allocations (tracemalloc, a separate run)."""
    res = subprocess.run([sys.executable, "-c", _CHILD, str(src), str(out),
                          "trace" if trace else "time"], check=True, capture_output=True,
                         text=True)
    out.unlink(missing_ok=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=600.0)
    ap.add_argument("--channels", type=int, default=8)
    ap.add_argument("--fs", type=float, default=25600.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--compare-chunk-size", type=int, default=4 << 20, metavar="BYTES",
                    help=f"chunk size to compare the default ({CHUNK_SIZE} bytes) with "
                    "(default: %(default)s)")
    args = ap.parse_args(argv)
    n = round(args.seconds * args.fs)
    data = _signals(n, args.channels)
    mb = data.nbytes / 1e6
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_ingest_") as tmp:
        d = Path(tmp)
        real_fsync = ident.foundation.atomic.os.fsync
        real_crc, real_combine = ident.recording.mcap._crc32, ident.recording.mcap._crc32_combine

        def without_fsync(fn, crc=real_crc, combine=real_combine):
            def run(path: Path) -> None:
                ident.foundation.atomic.os.fsync = lambda fd: None  # the writer's own cost
                ident.recording.mcap._crc32 = crc
                ident.recording.mcap._crc32_combine = combine
                try:
                    fn(path)
                finally:
                    ident.foundation.atomic.os.fsync = real_fsync
                    ident.recording.mcap._crc32 = real_crc
                    ident.recording.mcap._crc32_combine = real_combine
            return run

        mcap = lambda p: _mcap_write(p, data, args.fs)  # noqa: E731
        mcap_other = lambda p: _mcap_write(p, data, args.fs, args.compare_chunk_size)  # noqa: E731
        best = _interleaved({
            "save": lambda p: _np_save(p, data, False),
            "save_sync": lambda p: _np_save(p, data, True),
            "mcap": mcap,
            "mcap_nosync": without_fsync(mcap),
            "mcap_other": mcap_other,
            "mcap_other_nosync": without_fsync(mcap_other),
            # the standard library's CRC-32, for comparison (it has no crc32_combine)
            "mcap_zlib": without_fsync(mcap, zlib.crc32, None),
        }, d, args.repeat)
        t_save, t_save_sync, t_mcap = best["save"], best["save_sync"], best["mcap"]
        t_mcap_nosync, t_mcap_zlib = best["mcap_nosync"], best["mcap_zlib"]
        t_other, t_other_nosync = best["mcap_other"], best["mcap_other_nosync"]
        other = f"{args.compare_chunk_size / (1 << 20):g} MiB chunks"
        rows += [
            ("np.save (page cache)", "array", mb / t_save, 1.0, ""),
            ("np.save + fsync", "array", mb / t_save_sync, t_save / t_save_sync, ""),
            ("MCAP write (atomic, fsync), 1 MiB chunks", "array", mb / t_mcap, t_save / t_mcap,
             f"{t_save_sync / t_mcap:.2f} x np.save + fsync; {t_other / t_mcap:.3f} x the "
             f"throughput with {other}"),
            (f"MCAP write (atomic, fsync), {other}", "array", mb / t_other, t_save / t_other,
             ""),
            ("MCAP write, fsync off, 1 MiB chunks", "array", mb / t_mcap_nosync,
             t_save / t_mcap_nosync, f"{t_other_nosync / t_mcap_nosync:.3f} x the throughput "
             f"with {other}"),
            (f"MCAP write, fsync off, {other}", "array", mb / t_other_nosync,
             t_save / t_other_nosync, ""),
            ("MCAP write, fsync off, stdlib zlib CRC", "array", mb / t_mcap_zlib,
             t_save / t_mcap_zlib, ""),
        ]
        tiny_csv, tiny_uff = d / "tiny.csv", d / "tiny.uff"
        _write_csv(tiny_csv, data[:1000], args.fs)
        _write_uff(tiny_uff, data[:1000], args.fs)
        for kind, writer in (("CSV", _write_csv), ("UFF 58b", _write_uff)):
            src = d / ("big.csv" if kind == "CSV" else "big.uff")
            writer(src, data, args.fs)
            size = src.stat().st_size / 1e6
            base = _child(tiny_csv if kind == "CSV" else tiny_uff, d / "tiny.mcap")
            run = _child(src, d / "big.mcap")
            traced = _child(src, d / "big.mcap", trace=True)["traced_peak"] / 1e6
            rss = (run["maxrss_kib"] - base["maxrss_kib"]) / 1024
            rows.append((f"ingest {kind} -> MCAP", f"{size:.0f} MB file", mb / run["seconds"],
                         t_save / run["seconds"],
                         f"allocations peak {traced:.1f} MB; resident peak "
                         f"{run['maxrss_kib'] / 1024:.0f} MB vs {base['maxrss_kib'] / 1024:.0f}"
                         f" MB for a 1000-sample file ({rss:+.1f}); chunk "
                         f"{CHUNK * args.channels * 8 / 1e6:.1f} MB"))
            for p in (src, d / "big.mcap", d / "tiny.mcap"):
                p.unlink(missing_ok=True)
    table = pd.DataFrame(rows, columns=["step", "input", "throughput [MB/s of samples]",
                                        "vs np.save [-]", "notes"])
    crc = ident.recording.mcap._crc32.__module__
    print(f"{args.channels} channels x {args.fs:g} Hz x {args.seconds:g} s float32 = {mb:.1f} MB"
          f" of samples; best of {args.repeat} for the array rows; chunk CRC-32 from {crc}\n")
    print(table.to_markdown(index=False, floatfmt=".2f"))
    return 0


if __name__ == "__main__":
    sys.exit(main())

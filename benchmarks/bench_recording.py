"""Benchmark: writing and reading a recording of float32 samples, against np.save and np.load.

Compares, in the same run, on the same array (8 channels of float32 by default; ``--size-mb``
of samples, 64 MB by default, 500 for the acceptance of issue 15):

* writes: ``np.save`` (page cache only; and followed by ``fsync``) - the baselines; the
  recording through :class:`ident.recording.RecordingWriter` (atomic: temporary file, ``fsync``,
  rename; its data written to disk in the background while it writes), and with ``fsync`` and
  that background ``fdatasync`` disabled (the writer's own cost; and, as a diagnostic, also
  without its CRC-32s and NaN/inf check, which shows what those cost); the same records of the same
  profile written by the mcap library's own ``mcap.writer.Writer`` (uncompressed chunks of the
  same size, CRCs on, the same atomic output and block CRC-32s), which
  :class:`ident.recording.Recording` then reads back bit for bit; h5py (one contiguous
  dataset) if installed;
* reads, from the page cache (every file was just written): ``np.load`` - the baseline;
  ``Recording.read_time`` (one array) and ``Recording.iter_time`` (block by block, not joined);
  the mcap library's reader (``make_reader(validate_crcs=True).iter_messages``) joined into one
  array as ``read_time`` returns it; h5py if installed.

Every variant runs ``--repeat`` times, the variants interleaved round by round, and the best
time counts; writes start after ``os.sync()`` with the previous file removed (as in
bench_ingest.py, whose helpers this reuses). Every read is checked bit for bit against the array
(untimed). The files live in a temporary folder (``--tmp``, default the system's) removed at
the end.

Usage::

    python benchmarks/bench_recording.py [--size-mb 64] [--channels 8] [--repeat 5] [--tmp DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
from bench_ingest import _interleaved, _mcap_write, _np_save, _signals
from mcap.reader import make_reader
from mcap.records import Schema
from mcap.writer import CompressionType
from mcap.writer import Writer as McapLibWriter

import ident.foundation.atomic
import ident.recording.mcap
import ident.recording.writer
from ident.foundation.atomic import atomic_output
from ident.recording.profile import (
    DESCRIPTOR_ENCODING,
    PROFILE,
    PROFILE_VERSION,
    RAW_ENCODING,
    _descriptor,
)
from ident.recording.reader import Recording
from ident.recording.setup import ChannelInfo, TestSetup
from ident.recording.writer import CHUNK_SIZE

try:  # optional: skipped when not installed
    import h5py
except ImportError:  # pragma: no cover - depends on the environment
    h5py = None

FS = 25600.0


def _setup(names: list[str]) -> TestSetup:
    return TestSetup(channels=tuple(ChannelInfo(n, "m/s^2") for n in names))


def _block_length(path: Path) -> int:
    """The block length RecordingWriter chose (its default for this channel count and rate)."""
    with Recording(path) as rec:
        return rec.group("run1").block_length


def _mcap_lib_write(path: Path, data: np.ndarray, block_length: int) -> None:
    """The records RecordingWriter writes for one float32 time group, through the mcap
    library's Writer: header, setup and recording metadata, schema and channel, the blocks as
    messages, the group's closing record with every block's CRC-32; atomic like ours.

    The library buffers each chunk in memory and closes it once it reaches ``chunk_size`` (ours
    closes it before a message would take it past), and it cannot stream an attachment."""
    names = [f"ch{i + 1}" for i in range(data.shape[1])]
    crc32 = ident.recording.mcap._crc32
    with atomic_output(path, "wb") as fh:
        w = McapLibWriter(fh, chunk_size=CHUNK_SIZE, compression=CompressionType.NONE,
                          enable_crcs=True)
        w.start(profile=PROFILE, library="bench")
        w.add_metadata("piezo.recording", {"profile": PROFILE, "version": PROFILE_VERSION,
                                           "log_time_offset_ns": "0", "provenance": "{}"})
        w.add_metadata("piezo.setup", {"json": json.dumps(_setup(names).to_dict())})
        dtype = np.dtype("<f4")
        sid = w.register_schema("piezo.TimeBlock.run1", DESCRIPTOR_ENCODING, _descriptor(
            "time-block", dtype, [-1, len(names)], axes=["sample", "channel"], channels=names))
        cid = w.register_channel("/time/run1", RAW_ENCODING, sid, {
            "group": "run1", "fs": repr(FS), "t0": "0.0", "block_length": str(block_length),
            "log_time_offset_ns": "0", "exact_log_time": "true"})
        crcs = []
        for j, s in enumerate(range(0, data.shape[0], block_length)):
            block = memoryview(np.ascontiguousarray(data[s:s + block_length], dtype=dtype))
            t = round(s * 1e9 / FS)  # whole ns: the block length is a multiple of 2 at 25.6 kHz
            w.add_message(cid, log_time=t, data=block.cast("B"), publish_time=t, sequence=j)
            crcs.append(crc32(block))
        w.add_metadata("piezo.group", {
            "name": "run1", "n_samples": str(data.shape[0]), "n_blocks": str(len(crcs)),
            "block_crc32": ",".join(f"{c:08x}" for c in crcs)})
        w.finish()


def _h5_write(path: Path, data: np.ndarray) -> None:
    with h5py.File(path, "w") as f:
        f.create_dataset("run1", data=data)


def _mcap_lib_read(path: Path) -> np.ndarray:
    """The time blocks through the mcap library's reader (every chunk CRC checked), joined."""
    with open(path, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        summary = reader.get_summary()
        desc = json.loads(next(s for s in summary.schemas.values()
                               if isinstance(s, Schema)).data)
        n = sum(summary.statistics.channel_message_counts.values())
        blocks = [np.frombuffer(m.data, dtype=desc["dtype"])
                  for _, _, m in reader.iter_messages(topics=["/time/run1"])]
        assert len(blocks) == n
    return np.concatenate(blocks).reshape(-1, len(desc["channels"]))


def _read_time(path: Path) -> np.ndarray:
    with Recording(path) as rec:
        return rec.read_time().data


def _iter_time(path: Path) -> int:
    n = 0
    with Recording(path) as rec:
        for piece in rec.iter_time():
            n += piece.data.shape[0]
    return n


def _best(variants: dict[str, Callable[[], object]], repeat: int) -> dict[str, float]:
    """Best time of each variant, interleaved round by round."""
    best = dict.fromkeys(variants, np.inf)
    for _ in range(repeat):
        for name, fn in variants.items():
            t = time.perf_counter()
            fn()
            best[name] = min(best[name], time.perf_counter() - t)
    return best


def _without_fsync(fn: Callable[[Path], None]) -> Callable[[Path], None]:
    """``fn`` with the atomic output's fsync and the writer's background fdatasync (its
    write-back while writing) disabled: the writer's own cost."""
    def run(path: Path) -> None:
        osm = ident.foundation.atomic.os
        real = osm.fsync, osm.fdatasync
        osm.fsync = osm.fdatasync = lambda fd: None
        try:
            fn(path)
        finally:
            osm.fsync, osm.fdatasync = real
    return run


def _without_checks(fn: Callable[[Path], None]) -> Callable[[Path], None]:
    """Diagnostic only: ``fn`` with the CRC-32s and the NaN/inf check of the samples disabled
    (the file it writes has zero CRCs and is discarded): where the writer's time goes."""
    def run(path: Path) -> None:
        mc, tg = ident.recording.mcap, ident.recording.writer.TimeGroupWriter
        real = mc._crc32, mc._crc32_combine, tg._check_finite
        mc._crc32 = lambda data, value=0: 0
        mc._crc32_combine = lambda a, b, n: 0
        tg._check_finite = lambda self, x, first: None
        try:
            fn(path)
        finally:
            mc._crc32, mc._crc32_combine, tg._check_finite = real
    return run


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size-mb", type=float, default=64.0,
                    help="MB of samples (default %(default)s; the acceptance uses 500)")
    ap.add_argument("--channels", type=int, default=8)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--tmp", type=Path, default=None, help="folder for the files (default: "
                    "the system's temporary folder)")
    args = ap.parse_args(argv)
    load_before = os.getloadavg()
    n = round(args.size_mb * 1e6 / (4 * args.channels))
    data = _signals(n, args.channels)
    mb = data.nbytes / 1e6
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_recording_", dir=args.tmp) as tmp:
        d = Path(tmp)
        ours = d / "ours.mcap"
        _mcap_write(ours, data, FS)
        L = _block_length(ours)
        ours.unlink()
        writes = {
            "save": lambda p: _np_save(p, data, False),
            "save_sync": lambda p: _np_save(p, data, True),
            "ours": lambda p: _mcap_write(p, data, FS),
            "ours_nosync": _without_fsync(lambda p: _mcap_write(p, data, FS)),
            "ours_nosync_nocheck": _without_checks(_without_fsync(
                lambda p: _mcap_write(p, data, FS))),
            "lib": lambda p: _mcap_lib_write(p, data, L),
            "lib_nosync": _without_fsync(lambda p: _mcap_lib_write(p, data, L)),
        }
        if h5py is not None:
            writes["h5py"] = lambda p: _h5_write(p, data)
        w = _interleaved(writes, d, args.repeat)
        base, base_sync = w["save"], w["save_sync"]

        def wrow(name: str, key: str, note: str = "") -> None:
            sync = f"{base_sync / w[key]:.2f} x np.save + fsync"
            rows.append(("write", name, mb / w[key], base / w[key],
                         f"{sync}; {note}" if note else sync))

        rows.append(("write", "np.save (page cache)", mb / base, 1.0, "baseline"))
        wrow("np.save + fsync", "save_sync")
        wrow("RecordingWriter (atomic, fsync)", "ours",
             f"{w['lib'] / w['ours']:.2f} x the mcap library's Writer")
        wrow("RecordingWriter, fsync off", "ours_nosync",
             f"{w['lib_nosync'] / w['ours_nosync']:.2f} x the mcap library's Writer")
        wrow("diagnostic: RecordingWriter, fsync off, no CRC-32 and no NaN check "
             "(invalid file)", "ours_nosync_nocheck")
        wrow("mcap library Writer, same records (atomic, fsync)", "lib")
        wrow("mcap library Writer, fsync off", "lib_nosync")
        if h5py is not None:
            wrow("h5py, one contiguous dataset", "h5py")

        # the files to read, written once more (untimed); each read checked bit for bit
        npy, lib, h5 = d / "a.npy", d / "lib.mcap", d / "a.h5"
        _np_save(npy, data, False)
        _mcap_write(ours, data, FS)
        _mcap_lib_write(lib, data, L)
        with Recording(ours) as a, Recording(lib) as b:
            chunks = (a.chunk_count, b.chunk_count)
            assert b.read_time().data.tobytes() == data.tobytes()  # the same profile
        reads: dict[str, Callable[[], object]] = {
            "load": lambda: np.load(npy),
            "read_time": lambda: _read_time(ours),
            "iter_time": lambda: _iter_time(ours),
            "lib": lambda: _mcap_lib_read(ours),
        }
        if h5py is not None:
            _h5_write(h5, data)
            reads["h5py"] = lambda: h5py.File(h5, "r")["run1"][...]
        for key, fn in reads.items():
            got = fn()
            same = got == n if key == "iter_time" else got.tobytes() == data.tobytes()
            assert same, f"{key} did not return the samples written"
        r = _best(reads, args.repeat)
        rows.append(("read", "np.load", mb / r["load"], 1.0, "baseline"))
        rows.append(("read", "Recording.read_time", mb / r["read_time"],
                     r["load"] / r["read_time"],
                     f"{r['lib'] / r['read_time']:.2f} x the mcap library's reader"))
        rows.append(("read", "Recording.iter_time (blocks, not joined)", mb / r["iter_time"],
                     r["load"] / r["iter_time"], ""))
        rows.append(("read", "mcap library reader (CRCs checked), joined", mb / r["lib"],
                     r["load"] / r["lib"], ""))
        if h5py is not None:
            rows.append(("read", "h5py", mb / r["h5py"], r["load"] / r["h5py"], ""))
    table = pd.DataFrame(rows, columns=["operation", "variant", "throughput [MB/s]",
                                        "vs baseline [-]", "notes"])
    crc = ident.recording.mcap._crc32.__module__
    print(f"{args.channels} channels float32, {mb:.1f} MB of samples, blocks of {L} samples; "
          f"chunks: {chunks[0]} (RecordingWriter), {chunks[1]} (mcap Writer); best of "
          f"{args.repeat}; chunk CRC-32 from {crc}; h5py "
          f"{'installed' if h5py is not None else 'not installed (skipped)'}\n")
    print(table.to_markdown(index=False, floatfmt=".2f"))
    # the acceptance of issue 15 (write >= 0.5 of np.save), like for like and not
    print("\nwrite ratios (best times; > 1: ours is faster):")
    print(f"  RecordingWriter, fsync off / np.save (page cache):           "
          f"{w['save'] / w['ours_nosync']:.2f}  (neither syncs: the acceptance's comparison)")
    print(f"  RecordingWriter (atomic, fsync) / np.save + fsync:           "
          f"{w['save_sync'] / w['ours']:.2f}  (both on disk when they return)")
    print(f"  RecordingWriter (atomic, fsync) / np.save (page cache):      "
          f"{w['save'] / w['ours']:.2f}  (ours durable, np.save not)")
    print(f"  share of the fsync-off time spent on CRC-32s and NaN check:  "
          f"{1 - w['ours_nosync_nocheck'] / w['ours_nosync']:.2f}")
    print(f"load average (1, 5, 15 min) before: {_load(load_before)}, after: "
          f"{_load(os.getloadavg())} ({os.cpu_count()} CPUs)")
    return 0


def _load(avg: tuple[float, float, float]) -> str:
    return ", ".join(f"{x:.2f}" for x in avg)


if __name__ == "__main__":
    sys.exit(main())

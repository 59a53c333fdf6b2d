"""Regenerate the shipped recording of the paper's test beam and its truth model.

    python data/recording/generate.py [--seed 1] [--snr-db 40] [--out data/recording]

1. The "as-built" beam (``as_built_beam.toml``: the paper's beam with its patches' mass and
   stiffness and seven 1.5 g accelerometers) is Guyan-reduced to the five rotations of Table 2.
2. Modal calibration (:func:`ident.fe.calibration.calibrate_modes`): its stiffness and damping are
   rebuilt from its own mass-normalized mode shapes with Table 6's no-control frequencies
   (375.98 ... 20,753 rad/s) and damping ratios (0.0178 ... 0.0023), so the truth has exactly
   Table 6's modes while its mass, shapes and recovery matrix are those of the as-built beam
   (which the a-priori description does not know).
3. The truth keeps only the accelerometer rows of its recovery matrix (what the test measures)
   and is saved as ``truth_model.npz``.
4. A virtual modal test (:func:`ident.virtual_test.simulate_test`): burst random excitation of
   the two piezo actuators (on for the first quarter of each frame, 10 ms raised-cosine edges,
   then off), 6 frames of 2 s at 8192 Hz, responses of the two piezo sensors and
   the seven accelerometers' velocities, 40 dB SNR on every channel, anti-alias filter, 24-bit
   ADC; written as ``paper_beam_test.mcap`` (float32 samples; the truth's modes are not in it),
   in chunks of at most 1 MiB (one block each), so that a cut or a damaged byte loses at most
   one block (docs/recording-profile.md).

The same seed gives the same files, bit for bit (the recording's creation time is fixed to the
data set's date through ``SOURCE_DATE_EPOCH``).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ident.fe.beam import build_model
from ident.fe.calibration import calibrate_modes
from ident.fe.description import load_description
from ident.recording.reader import Recording
from ident.virtual_test import simulate_test

HERE = Path(__file__).resolve().parent
TABLE6_OMEGA = (375.98, 2330.2, 6535.8, 12919.0, 20753.0)  # rad/s, Table 6, no control
TABLE6_ZETA = (0.0178, 0.0041, 0.0038, 0.0022, 0.0023)
SOURCE_DATE_EPOCH = 1797120000  # 2026-12-13T00:00:00Z
ACCELEROMETERS = tuple(f"acc{i}" for i in range(1, 8))
TEST: dict[str, Any] = {"excitation": "burst", "fs": 8192.0, "frame_length": 2.0, "n_averages": 6,
                         "band": (5.0, 3900.0), "burst_fraction": 0.25, "adc_bits": 24}


def truth_model(description: Path = HERE / "as_built_beam.toml"):
    """The calibrated as-built model with the accelerometer recovery rows."""
    as_built = build_model(load_description(description), reduction="guyan")
    truth = calibrate_modes(
        as_built, np.asarray(TABLE6_OMEGA), np.asarray(TABLE6_ZETA),
        note="as-built beam (patch mass and stiffness, accelerometers) calibrated to Table 6",
    )
    if truth.recovery is None or truth.recovery_labels is None:
        raise RuntimeError("the as-built model has no recovery matrix for the accelerometers")
    rows = [truth.recovery_labels.index(a) for a in ACCELEROMETERS]
    return truth.replace(recovery=truth.recovery[rows], recovery_labels=ACCELEROMETERS,
                         units={**truth.units, "z": "m"})


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--snr-db", type=float, default=40.0)
    parser.add_argument("--out", type=Path, default=HERE)
    args = parser.parse_args(argv)
    # the recording's creation time is the data set's date, so the files are reproducible
    os.environ["SOURCE_DATE_EPOCH"] = str(SOURCE_DATE_EPOCH)
    args.out.mkdir(parents=True, exist_ok=True)
    truth = truth_model()
    truth.save(args.out / "truth_model.npz")
    sim = simulate_test(truth, snr_db=args.snr_db, seed=args.seed,
                        structure="Hanagud, Obal & Calise (1992) test beam, virtual as-built",
                        operator="data/recording/generate.py", date="2026-12-13", **TEST)
    path = sim.write(args.out / "paper_beam_test.mcap", dtype="float32", include_truth=False)
    with Recording(path) as rec:
        if rec.verify_chunks():
            raise RuntimeError(f"{path} fails its own CRC checks")
        chunks = rec.chunk_count
    lam = np.sort_complex(sim.truth.lam)
    print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB, {chunks} chunks) and "
          f"truth_model.npz; truth f [Hz]: {np.round(np.abs(lam) / (2 * np.pi), 3).tolist()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Issue 17's acceptance: the pinned beam's impact-plus-pulse test, from files to damping tables.

The test is made by ``data/lab_example/generate.py --example pinned`` (its own beam and truth,
no project code): five hammer hits and three voltage pulses on each actuator, one UFF 58b file
per acquisition, the same 13 channels in every file. It goes through the documented commands
only (data/lab_example/README.md, the pinned section):

    piezo ingest DIR/*.uff --channel-map DIR/channels.json \
        --test-setup data/lab_example/pinned_test.toml -o test.mcap
    piezo frf test.mcap --run all --into frf.mcap
    piezo modes frf.mcap --fmin 15 --fmax 1400 -o modes.csv
    piezo run test.mcap --run all --beam data/lab_example/pinned_beam.toml --sensors both \
        --design data/lab_example/pinned_design.toml --fmin 15 --fmax 1400 --out out

and is checked against ``truth.npz`` with numpy only: the truth's modes, and the truth's closed
loop u = -G y on the two piezo sensors with the gains the workflow designed.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from design.cli import main
from ident.recording import Recording

EXAMPLE = Path(__file__).resolve().parents[1] / "data" / "lab_example"
BAND = ["--fmin", "15", "--fmax", "1400"]
N_MODES = 6  # the truth's modes below 1400 Hz (32.17 ... 1200.87 Hz)

pytestmark = pytest.mark.slow  # about 25 s in all: generation 10 s, identification and design 10 s


def _piezo(*argv: str | Path) -> None:
    assert main([str(a) for a in argv]) == 0, argv


@pytest.fixture(scope="module")
def pinned(tmp_path_factory):
    root = tmp_path_factory.mktemp("pinned")
    data = root / "data"
    subprocess.run([sys.executable, str(EXAMPLE / "generate.py"), "--example", "pinned",
                    "--out", str(data)], check=True)
    rec, frf = root / "test.mcap", root / "frf.mcap"
    _piezo("ingest", *sorted(data.glob("*.uff")), "--channel-map", data / "channels.json",
           "--test-setup", EXAMPLE / "pinned_test.toml", "-o", rec)
    _piezo("frf", rec, "--run", "all", "--into", frf)
    _piezo("modes", frf, *BAND, "-o", root / "modes.csv")
    _piezo("run", rec, "--run", "all", "--beam", EXAMPLE / "pinned_beam.toml", "--sensors",
           "both", "--design", EXAMPLE / "pinned_design.toml", *BAND, "--out", root / "out")
    return root, np.load(data / "truth.npz")


def _truth_modes(truth) -> tuple[np.ndarray, np.ndarray]:
    f = np.asarray(truth["omega"]) / (2 * np.pi)
    keep = f < 1400.0
    return f[keep], np.asarray(truth["zeta"])[keep]


def test_each_run_has_its_own_reference(pinned):
    root, _ = pinned
    with Recording(root / "test.mcap") as rec:
        runs = {r.name: tuple(r.references or ()) for r in rec.setup.runs}
    # the idle excitation channels are noise: a run's reference is the channel that excites it
    assert runs == {"hammer": ("hammer",), "pair1": ("pair1_actuator",),
                    "pair2": ("pair2_actuator",)}


@pytest.mark.parametrize("table", ["modes.csv", "out/modes.csv"])
def test_modes_match_the_truth(pinned, table):
    root, truth = pinned
    f_true, z_true = _truth_modes(truth)
    modes = pd.read_csv(root / table)
    f_col = "f [Hz]" if table == "modes.csv" else "f identified [Hz]"
    z_col = "zeta [-]" if table == "modes.csv" else "zeta identified [-]"
    assert len(modes) == N_MODES == f_true.size
    f_err = modes[f_col].to_numpy() / f_true - 1
    z_err = modes[z_col].to_numpy() / z_true - 1
    # acceptance: 0.1 % and 10 % (measured: f within 1.5e-5, zeta within 0.1 %: 1 % noise on
    # the responses, 5 hits and 3 pulses per actuator, the exponential window's shift removed)
    assert np.abs(f_err).max() < 1e-3, f_err
    assert np.abs(z_err).max() < 0.10, z_err


def test_predicted_closed_loop_damping_matches_the_truth(pinned):
    root, truth = pinned
    gains = pd.read_csv(root / "out" / "gains.csv")
    damping = pd.read_csv(root / "out" / "damping.csv")
    inputs, outputs = list(truth["inputs"]), list(truth["outputs"])
    act = [inputs.index("pair1_actuator"), inputs.index("pair2_actuator")]
    sen = [outputs.index("pair1_sensor"), outputs.index("pair2_sensor")]
    A, B, C, D = truth["A"], truth["B"][:, act], truth["C"][sen], truth["D"][np.ix_(sen, act)]
    assert np.all(D == 0)  # current-amplifier sensors: no feedthrough, u = -G y closes as A - BGC
    cases = list(dict.fromkeys(gains["case"]))
    assert cases == ["full G", "diagonal G"]
    for case in cases:
        G = gains.loc[gains["case"] == case, "G [V/V]"].to_numpy().reshape(2, 2)  # g11 g12 g21 g22
        lam = np.linalg.eigvals(A - B @ G @ C)
        assert lam.real.max() < 0, case  # the truth closed loop is stable
        lam = lam[lam.imag > 0]
        omega = damping[f"{case} omega [rad/s]"].to_numpy()[:N_MODES]
        zeta = damping[f"{case} zeta [-]"].to_numpy()[:N_MODES]
        nearest = lam[np.abs(np.abs(lam)[None, :] - omega[:, None]).argmin(axis=1)]
        z_truth = -nearest.real / np.abs(nearest)
        open_loop = _truth_modes(truth)[1]
        # the gains matter: they raise the damping of modes 2-6 by 1.3 to 4.7 times (measured),
        # more than the 10 % below, so that a gain lost or of the wrong sign would fail it
        assert np.all(z_truth[1:] > 1.25 * open_loop[1:]), (case, z_truth / open_loop)
        # acceptance: 10 % (measured: within 0.7 %, the largest on mode 6, the highest in band)
        err = zeta / z_truth - 1
        assert np.abs(err).max() < 0.10, (case, err)


@pytest.mark.parametrize("run", ["pair1", "pair2"])
def test_validate_passes_the_identified_and_fails_the_a_priori_model(pinned, run, capsys):
    """``piezo validate`` on a pulse run (its free decays after the pulses): the model that
    ``piezo run`` identified passes, the a-priori model of the description fails. The sensor
    noise is the generator's (its floor is absolute: 40 dB below each response's rms in the
    first hit), read back from that file; --snr-db of each run's own rms would understate it,
    and a pre-trigger estimate (about 450 samples, +-3 %) is too coarse for the NIS test."""
    import pyuff

    root, _ = pinned
    first = {str(s.get("id1", "")).strip(): np.asarray(s["data"])
             for s in pyuff.UFF(str(root / "data" / "hammer_hit1.uff")).read_sets()
             if s["type"] == 58}
    noise = ",".join(f"{np.sqrt(np.mean(first[c] ** 2)) * 10 ** (-40 / 20):.6g}"
                     for c in ("pair1_sensor", "pair2_sensor"))
    apriori = root / "apriori.npz"
    _piezo("beam", EXAMPLE / "pinned_beam.toml", "-o", apriori)
    capsys.readouterr()
    verdicts = {}
    for name, model in (("identified", root / "out" / "identified_model.npz"),
                        ("a priori", apriori)):
        _piezo("validate", model, root / "test.mcap", "--run", run, "--noise-std", noise,
               "--out", root / f"validation-{run}-{name.replace(' ', '-')}")
        verdicts[name] = capsys.readouterr().out
    # measured: identified p = 0.53 / 0.41, NIS 2.004 / 1.993; a priori NIS 86 / 136
    assert "model passes the innovations test" in verdicts["identified"]
    assert "model fails the innovations test" in verdicts["a priori"]

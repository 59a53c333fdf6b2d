"""A lab's own test (issue 11): the shipped lab example from files to damping tables, CLI only.

The example (data/lab_example) was made by its own generator without the project's code; its
truth (truth.npz: the modes and the state-space model ``A, B, C`` with inputs pair1_actuator,
pair2_actuator, hammer and outputs pair1_sensor, pair2_sensor, acc1..acc6) is read here only
to judge the results. Every step is the ``piezo`` command of the README, run in-process.

Tolerances are issue 11's acceptance: modes in the band within 0.1 % (f) and 10 % (zeta) of
the truth; the predicted closed-loop zeta of each design case within 10 % of the truth's closed
loop with the same gain.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from design.cli import main
from ident.fe.model import StructuralModel

EXAMPLE = Path(__file__).resolve().parents[1] / "data" / "lab_example"
BEAM = EXAMPLE / "nominal_beam.toml"
# the README's bands: one band 5-1500 Hz gives modes as good, but the exact update of their
# shapes loses the mass matrix's definiteness (smallest eigenvalue -2.6e-7); two bands do not
BAND = ("--band", "5", "300", "--band", "300", "1500")
# the impact test: its 300-1500 Hz sub-band holds a noise pole at 1300 Hz (no truth mode), which
# the 100-1500 Hz sub-band does not select
IMPACT_BAND = ("--band", "5", "100", "--band", "100", "1500")
F_RTOL, ZETA_RTOL, CLOSED_LOOP_RTOL = 1e-3, 0.10, 0.10


@pytest.fixture(scope="module")
def truth():
    return np.load(EXAMPLE / "truth.npz")


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    """``piezo ingest`` of the burst and the impact test (metadata from the CSV comments)."""
    out = tmp_path_factory.mktemp("lab")
    paths = {}
    for test in ("burst", "impact"):
        paths[test] = out / f"{test}.mcap"
        assert main(["ingest", str(EXAMPLE / f"{test}_test.csv"), "--channel-map",
                     str(EXAMPLE / f"{test}_channels.json"), "-o", str(paths[test])]) == 0
    return paths


def _truth_in_band(truth) -> tuple[np.ndarray, np.ndarray]:
    f = truth["omega"] / (2 * np.pi)
    keep = (f > 5) & (f < 1500)
    return f[keep], truth["zeta"][keep]


def _check_modes(model_path: Path, truth) -> None:
    """The identified model's modes against the truth's in the band (issue 11's tolerances)."""
    model = StructuralModel.load(model_path)
    A = np.block([[np.zeros_like(model.M), np.eye(model.n_dof)],
                  [-np.linalg.solve(model.M, model.K), -np.linalg.solve(model.M, model.C)]])
    lam = np.linalg.eigvals(A)
    lam = np.sort_complex(lam[lam.imag > 0])
    f, zeta = np.abs(lam) / (2 * np.pi), -lam.real / np.abs(lam)
    f_true, zeta_true = _truth_in_band(truth)
    assert f.size >= f_true.size
    for ft, zt in zip(f_true, zeta_true, strict=True):
        i = int(np.argmin(np.abs(f - ft)))
        assert abs(f[i] / ft - 1) < F_RTOL, (ft, f)
        assert abs(zeta[i] / zt - 1) < ZETA_RTOL, (ft, zt, zeta[i])


def _warned_cases(stderr: str) -> set[str]:
    """The cases ``piezo design`` warned about: a closed-loop mode outside the trusted band."""
    prefix = "piezo: warning: case "
    return {line[len(prefix):].split(": ")[0]
            for line in stderr.splitlines() if line.startswith(prefix)}



PAPER_CASES = {"Q(a)", "Q(b)", "Q(c)", "G_p(a)", "G_d(a)"}


def _truth_closed_loop_check(out: Path, truth, warned: set[str],
                             cases: set[str] | None = None) -> None:
    """Each case's gain closed around the truth (u = -G y on the piezo sensors): stable, and,
    unless ``piezo design`` warned about it, its modes' zeta within 10 % of what the design
    predicted on the identified model; a warned case is off by more than 10 % somewhere (the
    warning is not idle)."""
    A, B, C = truth["A"], truth["B"], truth["C"]
    inputs, outputs = list(truth["inputs"]), list(truth["outputs"])
    act = [inputs.index("pair1_actuator"), inputs.index("pair2_actuator")]
    sen = [outputs.index("pair1_sensor"), outputs.index("pair2_sensor")]
    gains = pd.read_csv(out / "gains.csv")
    damping = pd.read_csv(out / "damping.csv").set_index("mode")
    assert len(gains.groupby("case")) >= 1
    for case, rows in gains.groupby("case", sort=False):
        G = np.zeros((2, 2))
        for element, g in zip(rows["element"], rows["G [V/V]"], strict=True):
            G[int(element[1]) - 1, int(element[2]) - 1] = g  # g_ij: actuator i, sensor j
        lam = np.linalg.eigvals(A - B[:, act] @ G @ C[sen])
        assert lam.real.max() < 0, case  # the truth's closed loop is stable
        if cases is not None and case not in cases:
            continue
        lam = lam[lam.imag > 0]
        omega_pred = damping[f"{case} omega [rad/s]"].to_numpy()
        zeta_pred = damping[f"{case} zeta [-]"].to_numpy()
        errors = []
        for om, zp in zip(omega_pred, zeta_pred, strict=True):
            near = lam[int(np.argmin(np.abs(np.abs(lam) - om)))]
            zt = -near.real / abs(near)
            errors.append(abs(zp / zt - 1))
        if case in warned:
            assert max(errors) > CLOSED_LOOP_RTOL, (case, errors)
        else:
            assert max(errors) < CLOSED_LOOP_RTOL, (case, errors)


@pytest.fixture(scope="module")
def burst_identified(recordings, tmp_path_factory):
    """``piezo identify`` of the burst test with the README's options: (exit code, model)."""
    model = tmp_path_factory.mktemp("burst") / "model.npz"
    code = main(["identify", str(recordings["burst"]), "--beam", str(BEAM), *BAND,
                 "-o", str(model)])
    return code, model


@pytest.mark.slow
def test_burst_test_modes_within_the_acceptance(burst_identified, truth):
    code, model = burst_identified
    assert code == 0
    _check_modes(model, truth)


@pytest.mark.slow
def test_burst_test_closed_loop_predicted_within_10_percent(burst_identified, truth, tmp_path,
                                                            capsys):
    """The default design file on the burst test's model, every case within 10 % of the
    truth's closed loop with the same gain. The voltage-limited cases (gains near 20 V/V) feel
    the truth's modes above the band (1762, 2433 Hz ...): on the five identified modes alone
    their modes 3-5 come out at 0.019/0.16/0.28 against the truth's 0.013/0.050/0.035; with the
    measured out-of-band residual in the evaluation plant, within 4 %. No case is warned."""
    code, model = burst_identified
    assert code == 0
    out = tmp_path / "design"
    capsys.readouterr()
    assert main(["design", str(model), "--out", str(out)]) == 0
    warned = _warned_cases(capsys.readouterr().err)
    assert not warned, warned
    _truth_closed_loop_check(out, truth, warned)


@pytest.mark.slow
def test_validate_passes_the_burst_model_and_fails_the_a_priori(burst_identified, recordings,
                                                                tmp_path, capsys):
    """`piezo validate` with its default settings (the noise stated as 40 dB SNR, as the test
    was acquired) on the burst test's free decays: the identified model passes (its sensors'
    rows fitted to the measured residues; before that fit, NIS mean 3.9), the a-priori fails."""
    code, model = burst_identified
    assert code == 0
    apriori = tmp_path / "apriori.npz"
    assert main(["beam", str(BEAM), "-o", str(apriori)]) == 0
    for path, verdict in ((model, "passes"), (apriori, "fails")):
        capsys.readouterr()
        assert main(["validate", str(path), str(recordings["burst"]), "--snr-db", "40",
                     "--out", str(tmp_path / verdict)]) == 0
        assert f"model {verdict} the innovations test" in capsys.readouterr().out


@pytest.mark.slow
def test_impact_test_through_the_same_commands(recordings, truth, tmp_path):
    """The impact test (hammer at the tip, its force the only reference: the modal masses come
    from the force residues) through the same ingest and identify."""
    model = tmp_path / "model.npz"
    assert main(["identify", str(recordings["impact"]), "--beam", str(BEAM), *IMPACT_BAND,
                 "-o", str(model)]) == 0
    _check_modes(model, truth)
    # no actuator was driven: their authority comes from the collocated sensors' residues
    provenance = StructuralModel.load(model).provenance
    assert "K_D = -K_s^T" in provenance["residue fit"]["actuators"]
    out = tmp_path / "design"
    assert main(["design", str(model), "--out", str(out)]) == 0
    # the paper's cases within 10 % (measured within 0.1 %); the voltage-limited ones would
    # need the out-of-band residual of the collocated loops, which a hammer test cannot measure
    _truth_closed_loop_check(out, truth, set(), cases=PAPER_CASES)


@pytest.fixture
def truth_modes(monkeypatch, truth):
    """The extraction replaced by the truth's modes (from truth.npz, in the FRFs' units and
    rows): the rest of the workflow, CLI included, judged without the extraction's errors."""
    import ident.update.identification as identification
    from ident.recording.datasets import ModalResult

    A, B, C = truth["A"], truth["B"], truth["C"]
    lam, V = np.linalg.eig(A)
    W = np.linalg.inv(V)
    f = np.abs(lam) / (2 * np.pi)
    idx = np.flatnonzero((lam.imag > 0) & (f > 5) & (f < 1500))
    idx = idx[np.argsort(f[idx])]
    outputs, inputs = list(truth["outputs"]), list(truth["inputs"])

    def extract(frf, *, fmin=None, fmax=None, **_):
        rows = [outputs.index(d) for d in frf.output_dofs]
        cols = [inputs.index(i) for i in frf.inputs]
        band = idx[(f[idx] >= (fmin or 0)) & (f[idx] < (fmax or np.inf))]
        # residue of mode r: C v_r w_r^T B (acc rows in m/s^2, sensors in V, per V)
        return SimpleNamespace(modes=ModalResult(
            lam=lam[band], phi=(C @ V[:, band])[rows], dof_labels=frf.output_dofs,
            L=(W[band] @ B[:, cols]), input_labels=tuple(frf.inputs), method="truth"))

    monkeypatch.setattr(identification, "automatic_modes", extract)


@pytest.mark.slow
def test_workflow_on_the_truths_modes_predicts_the_truths_closed_loop(
        truth_modes, recordings, truth, tmp_path, capsys):
    """Identification (reduction auto), design and its warnings through the CLI, with the
    extraction replaced by the truth's modes: independent of the extraction's quality."""
    model, out = tmp_path / "model.npz", tmp_path / "design"
    assert main(["identify", str(recordings["burst"]), "--beam", str(BEAM), *BAND,
                 "-o", str(model)]) == 0
    _check_modes(model, truth)
    provenance = StructuralModel.load(model).provenance
    assert list(provenance["trusted band [Hz]"]) == [5.0, 1500.0]
    report = model.with_suffix(".md").read_text()
    assert "Trustworthy band: 5 to 1500 Hz" in report
    capsys.readouterr()
    assert main(["design", str(model), "--out", str(out)]) == 0
    warned = _warned_cases(capsys.readouterr().err)
    assert not warned & PAPER_CASES, warned
    # the paper's cases; the voltage-limited ones: test_..._voltage_limited_cases below
    _truth_closed_loop_check(out, truth, warned, cases=PAPER_CASES)


@pytest.mark.slow
def test_truths_modes_predict_every_case_within_10_percent(
        truth_modes, recordings, truth, tmp_path, capsys):
    """On the truth's own modes (the extraction's errors left out) every case within 10 %,
    the voltage-limited ones with the measured out-of-band residual."""
    model, out = tmp_path / "model.npz", tmp_path / "design"
    assert main(["identify", str(recordings["burst"]), "--beam", str(BEAM), *BAND,
                 "-o", str(model)]) == 0
    capsys.readouterr()
    assert main(["design", str(model), "--out", str(out)]) == 0
    _truth_closed_loop_check(out, truth, _warned_cases(capsys.readouterr().err))


@pytest.mark.slow
def test_coarse_description_is_refined_automatically(truth_modes, recordings, truth,
                                                     tmp_path, capsys):
    """The lead's case on the truth's modes (the reduction alone, not the extraction):
    max_element_length = 0.02 gives 17 rotations, more than the 6 accelerometers; reduction auto
    condenses the mesh onto its 5 key nodes' rotations (Guyan, which the check accepts), says
    so, and identifies the truth's modes."""
    model = _identify_fine(recordings, tmp_path)
    _check_refined_to_key_rotations(capsys.readouterr().out, model)
    _check_modes(model, truth)


@pytest.mark.slow
def test_coarse_description_refines_or_refuses_in_one_line(recordings, tmp_path, capsys):
    """With the extraction as it is: an automatic refinement (said) or a one-line refusal,
    never a silent model."""
    fine = _fine_beam(tmp_path)
    model = tmp_path / "model.npz"
    code = main(["identify", str(recordings["burst"]), "--beam", str(fine), *BAND,
                 "--sensors", "both", "-o", str(model)])
    captured = capsys.readouterr()
    if code == 0:
        assert "note: reduction auto:" in captured.out
        assert StructuralModel.load(model).provenance["a priori"]["retained"] == "key rotations"
    else:
        assert code == 2 and not model.exists()
        lines = captured.err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(
            "piezo: error: no a-priori model of fine_beam.toml can hold the measured modes"), \
            captured.err
        assert "mesh refined to max_element_length" in lines[0]


@pytest.mark.slow
def test_impact_on_the_truths_modes(truth_modes, recordings, truth, tmp_path):
    """The impact variant with the extraction replaced by the truth's modes: the scaling to the
    force residues."""
    model = tmp_path / "model.npz"
    assert main(["identify", str(recordings["impact"]), "--beam", str(BEAM), *IMPACT_BAND,
                 "-o", str(model)]) == 0
    _check_modes(model, truth)


@pytest.mark.slow
def test_coarse_description_refined_on_the_measured_modes(recordings, truth, tmp_path,
                                                          capsys):
    """The lead's case with the extraction itself: 17 rotations, 6 accelerometers; condensed
    onto the 5 key rotations, said, the modes within the acceptance, and the design's closed
    loop within 10 % of the truth's where it stays in the band."""
    model = _identify_fine(recordings, tmp_path)
    _check_refined_to_key_rotations(capsys.readouterr().out, model)
    _check_modes(model, truth)
    out = tmp_path / "design"
    assert main(["design", str(model), "--out", str(out)]) == 0
    warned = _warned_cases(capsys.readouterr().err)
    assert not warned & PAPER_CASES, warned
    _truth_closed_loop_check(out, truth, warned)


def _fine_beam(tmp_path):
    """The lab example's description meshed at 20 mm: 17 rotations, more than the 6
    accelerometers."""
    fine = tmp_path / "fine_beam.toml"
    fine.write_text(BEAM.read_text().replace(
        "[model]", "[mesh]\nmax_element_length = 0.02\n\n[model]"))
    return fine


def _identify_fine(recordings, tmp_path):
    """``piezo identify`` of the burst run on :func:`_fine_beam`; the model file."""
    model = tmp_path / "model.npz"
    assert main(["identify", str(recordings["burst"]), "--beam", str(_fine_beam(tmp_path)),
                 *BAND, "-o", str(model)]) == 0
    return model


def _check_refined_to_key_rotations(printed, model):
    """The note of reduction auto's condensation onto the 5 key rotations, and its record."""
    assert "note: reduction auto: Guyan onto the 17 rotations of the description's mesh: 17 " \
           "coordinates, more than the 6 measured DOFs: Guyan onto the rotations of its 5 key " \
           "nodes used instead" in printed, printed
    record = StructuralModel.load(model).provenance
    assert record["a priori"]["retained"] == "key rotations"
    assert record["a priori"]["reduction"] == "guyan"
    assert record["a priori"]["n_coordinates"] == 5

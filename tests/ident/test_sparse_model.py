"""The sparse model path (issue 15): frequencies against an independent sparse baseline, the
sparse Guyan and SEREP against the dense ones, and the round-off warning of fine meshes.

The baseline is written here, independent of ident.fe: Hermite beam elements assembled into
scipy.sparse COO triplets and the lowest modes from ``eigsh`` in shift-invert mode.
"""

from __future__ import annotations

import math
import re
import warnings

import numpy as np
import pytest
import scipy.sparse
import scipy.sparse.linalg
from uniform_beam import LENGTH, RHO, B, E, H, cantilever_toml

from design.cli import main
from ident.fe.beam import (
    REFINED_ROUNDOFF_ELEMENTS,
    ROUNDOFF_ELEMENTS,
    MeshRoundoffWarning,
    build_fe,
    build_model,
    equivalent_elements,
    model_modes,
)
from ident.fe.description import DescriptionError, parse_description
from ident.fe.reduction import SingularStiffnessError, guyan, guyan_modes, normal_modes, serep

# the uniform cantilever with a measurement point at mid-span (tests/ident/uniform_beam.py)
MID = [("mid", 0.1)]


def baseline_omega(n_elements: int, n_modes: int = 5) -> np.ndarray:
    """Cantilever frequencies, rad/s: plain scipy.sparse Hermite assembly + eigsh."""
    EI, rhoA, h = E * B * H**3 / 12, RHO * B * H, LENGTH / n_elements
    k = EI / h**3 * np.array([[12, 6 * h, -12, 6 * h], [6 * h, 4 * h * h, -6 * h, 2 * h * h],
                              [-12, -6 * h, 12, -6 * h], [6 * h, 2 * h * h, -6 * h, 4 * h * h]])
    m = rhoA * h / 420 * np.array([[156, 22 * h, 54, -13 * h],
                                   [22 * h, 4 * h * h, 13 * h, -3 * h * h],
                                   [54, 13 * h, 156, -22 * h],
                                   [-13 * h, -3 * h * h, -22 * h, 4 * h * h]])
    dofs = 2 * np.arange(n_elements)[:, None] + np.arange(4)  # (w_a, theta_a, w_b, theta_b)
    rows, cols = np.repeat(dofs, 4, axis=1).ravel(), np.tile(dofs, 4).ravel()
    n = 2 * (n_elements + 1)
    K = scipy.sparse.coo_array((np.tile(k.ravel(), n_elements), (rows, cols)), shape=(n, n))
    M = scipy.sparse.coo_array((np.tile(m.ravel(), n_elements), (rows, cols)), shape=(n, n))
    K, M = K.tocsc()[2:, 2:], M.tocsc()[2:, 2:]  # clamped: w_0 = theta_0 = 0
    lam = scipy.sparse.linalg.eigsh(K, k=n_modes, M=M, sigma=-EI / (rhoA * LENGTH**4),
                                    which="LM", return_eigenvectors=False)
    return np.sqrt(np.sort(lam))


def _description(n_elements: int):
    import tomllib

    return parse_description(tomllib.loads(cantilever_toml(LENGTH / n_elements, points=MID)),
                             source="uniform.toml")


# 300 elements: each computation's round-off on the first frequency is about 2e-17 N^4 = 2e-7
# (benchmarks/bench_beam.py measures it against the closed form), so two independent sparse
# solutions agree to a few 1e-7; 1e-6 is the bound of issue 15's acceptance.
N_TEST = 300


@pytest.mark.parametrize("reduction", ["none", "serep"])
def test_model_frequencies_equal_an_independent_sparse_baseline(reduction):
    fe = build_fe(_description(N_TEST))
    assert fe.n_dof == 2 * N_TEST and fe.n_dof > 400  # on the sparse path
    modes = model_modes(fe, reduction=reduction, n_modes=5)
    np.testing.assert_allclose(modes.omega, baseline_omega(N_TEST), rtol=1e-6)
    # and the baseline is the cantilever: first root of cos x cosh x = -1 is 1.8751040687
    EI, rhoA = E * B * H**3 / 12, RHO * B * H
    assert modes.omega[0] == pytest.approx(1.8751040687**2 * math.sqrt(EI / (rhoA * LENGTH**4)),
                                           rel=1e-6)


def test_guyan_modes_equal_the_dense_guyan_model():
    fe = build_fe(_description(150))
    Ms, Ks = fe.assemble(sparse=True)
    M, K = fe.assemble()
    red = guyan(M, np.zeros_like(M), K, fe.K_s, fe.K_D, retained=fe.rotation_dofs)
    dense = normal_modes(red.M, red.K, n_modes=5)
    sparse = guyan_modes(Ms, Ks, retained=fe.rotation_dofs, n_modes=5, sigma=fe.shift())
    # the dense congruence T^T K T loses about 2e-17 N^4 = 1e-8 on the first eigenvalue here
    np.testing.assert_allclose(sparse.omega, dense.omega, rtol=1e-6)
    # mode shapes in the reduced coordinates, M_r-orthonormal, the dense ones (MAC = 1)
    np.testing.assert_allclose(sparse.phi.T @ red.M @ sparse.phi, np.eye(5), atol=1e-9)
    mac = (np.einsum("ik,ik->k", sparse.phi, red.M @ dense.phi)) ** 2
    assert np.all(mac > 1 - 1e-9), mac
    # a shift of zero works too (no rigid-body modes); another shift, another round-off, of
    # the order of 2e-17 N^4 = 1e-8
    direct = guyan_modes(Ms, Ks, retained=fe.rotation_dofs, n_modes=3)
    np.testing.assert_allclose(direct.omega, sparse.omega[:3], rtol=1e-7)


def test_guyan_frequencies_of_a_fine_mesh_bound_the_full_ones():
    modes = model_modes(build_fe(_description(N_TEST)), reduction="guyan", n_modes=5)
    full = baseline_omega(N_TEST)
    # Rayleigh-Ritz: at or above the full model's frequencies (to their round-off, 2e-7), and
    # close: condensing the translations costs about 0.2 (h/L)^2 per mode number squared
    # (measured: 2.2e-6 on the first mode at 300 elements, 1.2e-4 on the fifth)
    assert np.all(modes.omega >= full * (1 - 1e-6))
    assert np.all(modes.omega <= full * (1 + 2e-4))


def test_sparse_guyan_and_serep_equal_the_dense_ones():
    fe = build_fe(_description(40))
    Ms, Ks = fe.assemble(sparse=True)
    M, K = fe.assemble()
    C, Cs = 3.0 * M + 2e-6 * K, 3.0 * Ms + 2e-6 * Ks
    a = fe.rotation_dofs
    for method in (guyan, serep):
        d = method(M, C, K, fe.K_s, fe.K_D, retained=a, recovery=fe.output_rows)
        s = method(Ms, Cs, Ks, fe.K_s, fe.K_D, retained=a, recovery=fe.output_rows,
                   **({"sigma": fe.shift()} if method is serep else {}))
        for key in ("T", "M", "C", "K", "K_s", "K_D", "recovery"):
            x, y = getattr(d, key), getattr(s, key)
            np.testing.assert_allclose(y, x, rtol=1e-8, atol=1e-10 * np.abs(x).max(initial=0.0),
                                       err_msg=f"{method.__name__} {key}")
    # SEREP with few modes on the sparse eigensolver: the reduced model has exactly those
    s = serep(Ms, Cs, Ks, fe.K_s, fe.K_D, retained=a, n_modes=4, sigma=fe.shift())
    lam = np.sort(np.linalg.eigvals(np.linalg.pinv(s.M) @ s.K).real)[-4:]  # rank 4
    # the pseudo-inverse of the rank-4 M_r costs digits: 1e-8 measured; a wrong mode is 1e-3 off
    np.testing.assert_allclose(np.sqrt(lam), normal_modes(M, K, n_modes=4).omega, rtol=1e-7)


def test_build_model_above_the_sparse_threshold_equals_the_dense_reduction():
    desc = _description(250)
    model = build_model(desc, reduction="guyan")
    fe = build_fe(desc)
    M, K = fe.assemble()
    red = guyan(M, np.zeros_like(M), K, fe.K_s, fe.K_D, retained=fe.rotation_dofs,
                recovery=fe.output_rows)
    np.testing.assert_allclose(model.K, red.K, rtol=1e-8, atol=1e-10 * np.abs(red.K).max())
    np.testing.assert_allclose(model.M, red.M, rtol=1e-8, atol=1e-10 * np.abs(red.M).max())
    np.testing.assert_allclose(model.recovery, np.vstack([red.T, red.recovery]), rtol=1e-8,
                               atol=1e-12)


def test_sparse_path_refuses_rigid_body_modes_the_reduction_cannot_represent():
    import tomllib

    raw = tomllib.loads(cantilever_toml(LENGTH / 250, points=MID))
    raw["boundary"] = {"left": {"type": "free"}, "right": {"type": "free"}}
    desc = parse_description(raw, source="free.toml")
    fe = build_fe(desc)
    Ms, Ks = fe.assemble(sparse=True)
    with pytest.raises(SingularStiffnessError, match="K_oo"):
        guyan(Ms, 0 * Ms, Ks, fe.K_s, fe.K_D, retained=fe.rotation_dofs)
    with pytest.raises(SingularStiffnessError, match="K_oo"):
        guyan_modes(Ms, Ks, retained=fe.rotation_dofs, n_modes=3, sigma=fe.shift())
    for reduction in ("guyan", "serep"):
        with pytest.raises(DescriptionError, match=r"^free\.toml: boundary: the structure has "
                           r"rigid-body modes \(left free, right free\)"):
            model_modes(fe, reduction=reduction, n_modes=5)
    # the full model has them: two zero frequencies, then the free-free beam's first
    modes = model_modes(fe, reduction="none", n_modes=3)
    EI, rhoA = E * B * H**3 / 12, RHO * B * H
    assert np.all(modes.omega[:2] < 1e-3 * modes.omega[2])
    assert modes.omega[2] == pytest.approx(4.7300407449**2 * math.sqrt(EI / (rhoA * LENGTH**4)),
                                           rel=1e-6)


def test_model_modes_checks_n_modes():
    fe = build_fe(_description(4))
    with pytest.raises(ValueError, match=r"n_modes must be in 1\.\.4 \(the model's DOFs\)"):
        model_modes(fe, reduction="guyan", n_modes=5)


def test_piezo_beam_prints_the_baseline_frequencies(tmp_path, capsys):
    path = tmp_path / "uniform.toml"
    path.write_text(cantilever_toml(LENGTH / N_TEST, points=MID))
    assert main(["beam", str(path), "--reduction", "none"]) == 0
    out = capsys.readouterr().out
    table = out.split("frequencies:")[1].splitlines()[2:7]
    omega = np.array([float(line.split()[1]) for line in table])
    np.testing.assert_allclose(omega, baseline_omega(N_TEST), rtol=5e-6)  # printed to 6 digits
    assert re.search(rf"DOFs: {2 * N_TEST} physical \(free\), {2 * N_TEST} in the model "
                     r"\(none: w_1, theta_1, w_2, .*, \.\.\., .*theta_300\)", out)


def test_a_mesh_beyond_the_roundoff_crossover_warns(tmp_path, capsys):
    n = ROUNDOFF_ELEMENTS + 100
    assert equivalent_elements(np.linspace(0.0, 1.0, n + 1)) == pytest.approx(n, rel=1e-12)
    # one short element counts like (L/h)^3 of them: as fine as 100 elements of L/100
    assert equivalent_elements(np.array([0.0, 0.01, 1.0])) == pytest.approx(
        (100.0**3 + (1 / 0.99) ** 3) ** 0.25)
    # the assembled matrices (the model file's, and eigenvalues computed from them) warn beyond
    # ROUNDOFF_ELEMENTS; the frequencies refined from element energies only beyond
    # REFINED_ROUNDOFF_ELEMENTS
    fe = build_fe(_description(n))
    with pytest.warns(MeshRoundoffWarning, match=r"uniform\.toml: mesh\.max_element_length: "
                      r"the mesh is as fine as 700 equal elements, beyond the 600 where "
                      r"round-off overtakes discretization error in the assembled matrices"):
        build_model(_description(n), reduction="none")
    with pytest.warns(MeshRoundoffWarning, match="beyond the 600"):
        model_modes(fe, reduction="none", n_modes=5, refine=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error", MeshRoundoffWarning)
        model_modes(fe, reduction="none", n_modes=5)
    fine = build_fe(_description(REFINED_ROUNDOFF_ELEMENTS + 100))
    with pytest.warns(MeshRoundoffWarning, match=rf"as fine as {REFINED_ROUNDOFF_ELEMENTS + 100} "
                      rf"equal elements, beyond the {REFINED_ROUNDOFF_ELEMENTS} where round-off "
                      "overtakes discretization error in the frequencies refined from element "
                      "energies"):
        model_modes(fine, reduction="none", n_modes=5)
    # piezo beam prints refined frequencies (no warning at 700 elements); with -o it writes the
    # assembled model, and says so once
    path = tmp_path / "uniform.toml"
    path.write_text(cantilever_toml(LENGTH / n, points=MID))
    assert main(["beam", str(path)]) == 0
    assert capsys.readouterr().err == ""
    assert main(["beam", str(path), "-o", str(tmp_path / "model.npz")]) == 0
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("piezo: warning: uniform.toml: mesh."), err
    assert "in the assembled matrices" in err[0]

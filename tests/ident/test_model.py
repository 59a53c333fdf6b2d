"""The shared StructuralModel: validation, state-space form (Eqs. 50-52) and the model file."""

import numpy as np
import pytest

from ident import ModelFileError, ShapeError, StructuralModel


def _model(rng: np.random.Generator, n: int = 4) -> StructuralModel:
    X = rng.standard_normal((n, n))
    M = X @ X.T + n * np.eye(n)
    K = np.diag(rng.uniform(1, 10, n))
    return StructuralModel(
        M=M, C=0.01 * K, K=K, K_s=rng.standard_normal((2, n)), K_D=rng.standard_normal((n, 2)),
        recovery=rng.standard_normal((3, n)), units={"q": "rad"},
        provenance={"producer": "test", "inputs": {"x": {"sha256": "00"}}},
    )


def test_round_trip_is_bit_exact(tmp_path):
    m = _model(np.random.default_rng(1))
    path = m.save(tmp_path / "model.npz")
    back = StructuralModel.load(path)
    assert back.equals(m)
    for key in ("M", "C", "K", "K_s", "K_D", "recovery"):
        assert getattr(back, key).tobytes() == getattr(m, key).tobytes()
    assert dict(back.provenance) == dict(m.provenance) or back.provenance == m.provenance


def test_state_space_matches_second_order_eigenvalues():
    m = _model(np.random.default_rng(2))
    plant = m.state_space()
    A, B, C = plant.A, plant.B, plant.C
    n = m.n_dof
    # Quadratic eigenvalue problem (lam^2 M + lam C + K) phi = 0 solved independently by
    # linearization with the symmetric pencil; the eigenvalues must coincide.
    from scipy.linalg import eig

    Z = np.zeros((n, n))
    lhs = np.block([[Z, np.eye(n)], [-m.K, -m.C]])
    rhs = np.block([[np.eye(n), Z], [Z, m.M]])
    lam_ref = eig(lhs, rhs, right=False)
    lam = np.linalg.eigvals(A)
    # pair each eigenvalue with its nearest reference (sorting conjugate pairs is ambiguous)
    nearest = np.min(np.abs(lam[:, None] - lam_ref[None, :]), axis=1)
    assert np.all(nearest <= 1e-10 * np.abs(lam))
    assert np.allclose(B[n:], -np.linalg.solve(m.M, m.K_D))
    assert np.array_equal(C[:, n:], m.K_s)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"M": np.ones((3, 4))}, "M must have shape"),
        ({"K": np.array([[1.0, 2.0], [0.0, 1.0]])}, "K must have shape"),
        ({"C": np.full((4, 4), np.nan)}, "C must be finite"),
        ({"K_s": np.ones((2, 3))}, r"K_s must have shape \(any, 4\)"),
        ({"dof_labels": ("a", "b")}, "dof_labels must have 4 entries"),
    ],
)
def test_bad_fields_are_named(change, match):
    m = _model(np.random.default_rng(3))
    with pytest.raises(ValueError, match=match):
        m.replace(**change)


def test_asymmetric_mass_is_rejected():
    m = _model(np.random.default_rng(4))
    M = m.M.copy()
    M[0, 1] += 1.0
    with pytest.raises(ValueError, match="M must be symmetric"):
        m.replace(M=M)
    assert issubclass(ShapeError, ValueError)


def test_load_rejects_other_files(tmp_path):
    bad = tmp_path / "x.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(ModelFileError, match="is not a model file"):
        StructuralModel.load(bad)
    np.savez(tmp_path / "y.npz", M=np.eye(2))
    with pytest.raises(ModelFileError, match="no readable 'meta'"):
        StructuralModel.load(tmp_path / "y.npz")
    with pytest.raises(ModelFileError, match="does not exist"):
        StructuralModel.load(tmp_path / "missing.npz")


def test_atomic_write_files_removes_stale_outputs(tmp_path):
    from ident.foundation.atomic import atomic_write_files

    atomic_write_files(tmp_path, {"a.csv": b"1", "t.md": b"old", "run.json": b"{}"})
    atomic_write_files(tmp_path, {"a.csv": b"2", "run.json": b"{}"}, stale=("t.md", "x.md"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv", "run.json"]
    assert (tmp_path / "a.csv").read_bytes() == b"2"
    assert oct((tmp_path / "a.csv").stat().st_mode & 0o777) != oct(0o600)  # not mkstemp's


def test_atomic_output_refuses_a_folder_as_target_before_writing(tmp_path):
    # it used to write the whole temporary file, then fail at the rename naming the temp file
    from ident.foundation.atomic import atomic_output
    from ident.foundation.errors import InputError

    (tmp_path / "out").mkdir()
    with pytest.raises(InputError, match="it is a folder; name a file"):
        with atomic_output(tmp_path / "out") as fh:
            fh.write(b"never")
    assert [p.name for p in tmp_path.iterdir()] == ["out"]

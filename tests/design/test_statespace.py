"""The one state-space type: validation, the second-order form (Eqs. 47-52), the (A, B, C) or
system calling convention of the design functions, python-control round trips and python-control's
LQR/LQE/c2d as independent references, and the module contract of design/ (no private imports
across modules, the lazy export map)."""

from __future__ import annotations

import ast
import dataclasses
import importlib
import inspect
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from design.compensators.compensator import Compensator, closed_loop
from design.compensators.lqg import lqg
from design.solvers.discretization import discretize
from design.solvers.output_feedback import optimal_output_feedback, output_feedback_cost
from design.solvers.riccati import continuous_riccati, discrete_riccati
from design.studies.paper import load_paper_example
from ident.foundation.errors import InputError
from ident.foundation.statespace import (
    StateSpace,
    accepts_system,
    as_state_space,
    from_model,
    from_second_order,
)

EX = load_paper_example()
REPO = Path(__file__).resolve().parents[2]


def _rel(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(b)))


def _small_system(seed: int = 1) -> StateSpace:
    """Three lightly damped modes (1, 2.5, 4 rad/s), random B and C: well scaled."""
    rng = np.random.default_rng(seed)
    A = scipy.linalg.block_diag(*[[[0, 1], [-w * w, -0.02 * w]] for w in (1.0, 2.5, 4.0)])
    return StateSpace(A, rng.standard_normal((6, 2)), rng.standard_normal((2, 6)))


# ------------------------------------------------------------------------------ the type
def test_defaults_copies_and_immutability():
    A = np.array([[0.0, 1.0], [-4.0, -0.2]])
    sys_ = StateSpace(A, [[0.0], [1.0]], [[0.0, 3.0]])
    assert sys_.D.shape == (1, 1) and not np.any(sys_.D)
    assert sys_.dt is None and not sys_.is_discrete and sys_.is_strictly_proper
    assert sys_.state_labels == ("x1", "x2")
    assert sys_.input_labels == ("u1",) and sys_.output_labels == ("y1",)
    assert sys_.state_units == ("", "") and sys_.input_units == ("",)
    A[0, 0] = 99.0  # a copy was taken
    assert sys_.A[0, 0] == 0.0
    with pytest.raises(ValueError, match="read-only"):
        sys_.A[0, 0] = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        sys_.dt = 0.1  # type: ignore[misc]
    other = sys_.replace(dt=1e-3)
    assert type(other) is StateSpace and other.dt == 1e-3 and other.state_labels == ("x1", "x2")
    with pytest.raises(TypeError, match="unknown field"):
        sys_.replace(E=np.eye(2))


GOOD = {"A": np.array([[0.0, 1.0], [-4.0, -0.2]]), "B": np.array([[0.0], [1.0]]),
        "C": np.array([[0.0, 3.0]])}


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"A": np.ones((2, 3))}, r"A must have shape \(2, 2\)"),
        ({"A": np.ones(2)}, r"A must be 2-d"),
        ({"B": np.ones((3, 1))}, r"B must have shape \(2, any\)"),
        ({"C": np.ones((1, 3))}, r"C must have shape \(any, 2\)"),
        ({"D": np.ones((2, 1))}, r"D must have shape \(1, 1\)"),
        ({"A": np.array([[np.nan, 1.0], [0.0, 0.0]])}, "A must be finite"),
        ({"B": np.array([[1j], [0.0]])}, "B must be real"),
        ({"dt": 0.0}, "dt must be a positive number of seconds"),
        ({"dt": True}, "dt must be a positive number of seconds"),
        ({"dt": float("inf")}, "dt must be a positive number of seconds"),
        ({"state_labels": ["q"]}, "state_labels must have 2 entries"),
        ({"input_labels": ["a", "b"]}, "input_labels must have 1 entries"),
        ({"state_labels": ["q", "q"]}, "state_labels must be unique"),
        ({"output_units": ["V", "V"]}, "output_units must have 1 entries"),
    ],
)
def test_bad_fields_are_named(change, match):
    with pytest.raises(InputError, match=match) as info:
        StateSpace(**{**GOOD, **change})
    assert isinstance(info.value, ValueError)


def test_static_gain_has_no_states():
    G = np.array([[1.0, 2.0]])
    comp = Compensator.static(G)
    assert isinstance(comp, StateSpace) and comp.n_states == 0
    assert (comp.n_inputs, comp.n_outputs) == (2, 1) and np.array_equal(comp.D, -G)
    assert type(comp.scaled(2.0)) is Compensator and np.array_equal(comp.scaled(2.0).D, -2 * G)


# ------------------------------------------------------------------------------ Eqs. 47-52
def test_second_order_form_closed_form():
    # M q'' + C q' + K q = -K_D u, y = K_s q' with M = 2, C = 0.4, K = 8, K_D = 1, K_s = 3:
    # A = [[0, 1], [-4, -0.2]], B = [[0], [-0.5]], C = [[0, 3]] (Eqs. 50-52)
    ss = from_second_order([[2.0]], [[0.4]], [[8.0]], [[1.0]], [[3.0]], dof_labels=["theta"],
                           dof_unit="rad", input_unit="V", output_unit="V")
    # M^-1 by Cholesky (sqrt(2) factors): to round-off
    assert np.allclose(ss.A, [[0.0, 1.0], [-4.0, -0.2]], rtol=1e-15, atol=0)
    assert np.allclose(ss.B, [[0.0], [-0.5]], rtol=1e-15, atol=0)
    assert np.array_equal(ss.C, [[0.0, 3.0]])
    assert ss.state_labels == ("theta", "theta'") and ss.state_units == ("rad", "rad/s")
    assert ss.input_units == ("V",) and ss.output_units == ("V",)
    with pytest.raises(InputError, match="M must be positive definite"):
        from_second_order([[-1.0]], [[0.0]], [[1.0]], [[1.0]], [[1.0]])
    with pytest.raises(InputError, match="K must be symmetric"):
        from_second_order(np.eye(2), np.zeros((2, 2)), [[1.0, 2.0], [0.0, 1.0]], np.ones((2, 1)),
                          np.ones((1, 2)))


def test_structural_model_state_space_carries_labels_and_units(data_dir):
    from ident import build_model, load_description

    model = build_model(load_description(data_dir / "beam" / "paper_beam.toml"))
    ss = model.state_space()
    assert isinstance(ss, StateSpace) and from_model(model).A.tobytes() == ss.A.tobytes()
    n = model.n_dof
    assert ss.state_labels[:n] == model.dof_labels
    assert ss.state_labels[n:] == tuple(f"{s}'" for s in model.dof_labels)
    assert ss.input_labels == model.actuator_labels
    assert ss.output_labels == model.sensor_labels
    assert ss.state_units == ("rad",) * n + ("rad/s",) * n
    assert set(ss.input_units) == {"V"} and set(ss.output_units) == {"V"}
    # the same matrices as the second-order form built directly
    direct = from_second_order(model.M, model.C, model.K, model.K_D, model.K_s)
    for key in "ABC":
        assert getattr(direct, key).tobytes() == getattr(ss, key).tobytes()


# ------------------------------------------------------------------------------ calling forms
def test_as_state_space_forms():
    ss = StateSpace(**GOOD)
    assert as_state_space(ss) is ss
    built = as_state_space(GOOD["A"], GOOD["B"], GOOD["C"])
    assert np.array_equal(built.A, GOOD["A"])
    with pytest.raises(TypeError, match="not both"):
        as_state_space(ss, GOOD["B"], GOOD["C"])
    with pytest.raises(TypeError, match="three matrices"):
        as_state_space(GOOD["A"])


def test_design_functions_take_a_system_or_the_matrices():
    Q, R = EX.Q["a"], EX.R
    plant = StateSpace(EX.A, EX.B, EX.C)
    ref = optimal_output_feedback(EX.A, EX.B, EX.C, Q, R, EX.X0)
    for res in (optimal_output_feedback(plant, Q, R, EX.X0),
                optimal_output_feedback(sys=plant, Q=Q, R=R, X0=EX.X0),
                optimal_output_feedback(A=EX.A, B=EX.B, C=EX.C, Q=Q, R=R, X0=EX.X0)):
        assert res.G.tobytes() == ref.G.tobytes() and res.J == ref.J
    assert output_feedback_cost(plant, Q, R, EX.X0, ref.G) == output_feedback_cost(
        EX.A, EX.B, EX.C, Q, R, EX.X0, ref.G)
    assert np.array_equal(closed_loop(plant, ref.G).A, closed_loop(EX.A, EX.B, EX.C, ref.G).A)


@pytest.mark.parametrize(
    ("call", "error", "match"),
    [
        (lambda p: optimal_output_feedback(p.replace(dt=1e-3), EX.Q["a"], EX.R, EX.X0),
         InputError, "must be continuous-time"),
        (lambda p: optimal_output_feedback(p.replace(D=np.ones((2, 2))), EX.Q["a"], EX.R, EX.X0),
         InputError, "must have D = 0"),
        (lambda p: optimal_output_feedback(p, EX.Q["a"], EX.R, EX.X0, B=EX.B),
         TypeError, "not both"),
        (lambda p: optimal_output_feedback(EX.A, EX.B, EX.C, EX.Q["a"], EX.R, EX.X0, A=EX.A),
         TypeError, "multiple values for argument 'A'"),
        (lambda p: optimal_output_feedback(EX.A, B=EX.B, Q=EX.Q["a"], R=EX.R, X0=EX.X0),
         TypeError, "missing C"),
        (lambda p: optimal_output_feedback(p, EX.Q["a"], EX.R, EX.X0, tolerance=1.0),
         TypeError, "unexpected keyword argument 'tolerance'"),
    ],
)
def test_calling_form_errors(call, error, match):
    with pytest.raises(error, match=match):
        call(StateSpace(EX.A, EX.B, EX.C))


def test_accepts_system_passes_the_plant_as_state_space():
    @accepts_system(continuous=False, strictly_proper=False)
    def size(plant: StateSpace, k: int = 1) -> tuple[int, int, int, int]:
        return plant.n_states, plant.n_inputs, plant.n_outputs, k

    assert size(np.eye(3), np.ones((3, 2)), np.ones((1, 3)), 5) == (3, 2, 1, 5)
    assert size(StateSpace(np.eye(3), np.ones((3, 2)), np.ones((1, 3)), dt=0.1)) == (3, 2, 1, 1)
    assert list(inspect.signature(size).parameters) == ["plant", "k"]


# ------------------------------------------------------------------------------ python-control
def test_control_round_trip():
    control = pytest.importorskip("control")
    ss = from_second_order(np.eye(2), 0.1 * np.eye(2), np.diag([4.0, 9.0]), np.ones((2, 1)),
                           np.ones((1, 2)), dof_labels=["a", "b"], input_labels=["pair1"],
                           output_labels=["s1"])
    cs = ss.to_control()
    assert isinstance(cs, control.StateSpace) and cs.dt == 0
    assert list(cs.state_labels) == ["a", "b", "a'", "b'"] and list(cs.input_labels) == ["pair1"]
    back = StateSpace.from_control(cs)
    for key in "ABCD":
        assert getattr(back, key).tobytes() == getattr(ss, key).tobytes()
    assert back.dt is None and back.state_labels == ss.state_labels
    assert back.output_labels == ss.output_labels
    # discrete, and a static gain (no states; python-control leaves its timebase unspecified)
    d = StateSpace.from_control(ss.replace(dt=1e-3).to_control())
    assert d.dt == 1e-3
    static = StateSpace.from_control(Compensator.static([[2.0]]).to_control())
    assert static.n_states == 0 and static.D.tolist() == [[-2.0]] and static.dt is None
    with pytest.raises(InputError, match="needs its sample time"):
        StateSpace.from_control(control.ss([[0.5]], [[1.0]], [[1.0]], 0, dt=True))


def test_design_functions_take_a_control_state_space():
    pytest.importorskip("control")
    Q, R = EX.Q["a"], EX.R
    ref = optimal_output_feedback(EX.A, EX.B, EX.C, Q, R, EX.X0)
    res = optimal_output_feedback(StateSpace(EX.A, EX.B, EX.C).to_control(), Q, R, EX.X0)
    assert res.G.tobytes() == ref.G.tobytes()


def test_continuous_riccati_matches_control_lqr():
    control = pytest.importorskip("control")
    for plant, Q, R in ((_small_system(), np.eye(6), np.eye(2)),
                        (StateSpace(EX.A, EX.B, EX.C), EX.Q["a"], EX.R)):
        K, P, _ = control.lqr(plant.to_control(), Q, R)
        ours = continuous_riccati(plant.A, plant.B, Q, R)
        # both solve the same equation to round-off (ours in balanced coordinates)
        assert _rel(ours.gain, K) < 1e-9 and _rel(ours.P, P) < 1e-9


def test_lqg_estimator_matches_control_lqe():
    control = pytest.importorskip("control")
    plant = _small_system()
    W, V = np.eye(6), 1e-2 * np.eye(2)
    design = lqg(plant, np.eye(6), np.eye(2), W=W, V=V)
    L, S, _ = control.lqe(plant.A, np.eye(6), plant.C, W, V)
    assert _rel(design.estimator_gain, L) < 1e-9 and _rel(design.S, S) < 1e-9
    K, _, _ = control.lqr(plant.to_control(), np.eye(6), np.eye(2))
    assert _rel(design.regulator_gain, K) < 1e-9


def test_discretization_and_discrete_riccati_match_control():
    control = pytest.importorskip("control")
    plant = _small_system()
    d = discretize(plant, 0.1)
    ref = control.c2d(plant.to_control(), 0.1, "zoh")
    assert d.dt == 0.1 and d.input_labels == plant.input_labels
    assert _rel(d.A, ref.A) < 1e-13 and _rel(d.B, ref.B) < 1e-13
    K, P, _ = control.dlqr(d.to_control(), np.eye(6), np.eye(2))
    ours = discrete_riccati(d.A, d.B, np.eye(6), np.eye(2))
    assert _rel(ours.gain, K) < 1e-10 and _rel(ours.P, P) < 1e-10
    with pytest.raises(InputError, match="already discrete"):
        discretize(d, 0.1)


def test_closed_loop_matches_control_feedback():
    """The LQG loop closed by :func:`closed_loop` has the poles of python-control's
    ``feedback(plant, compensator, sign=+1)`` (the compensator's output is ``u``, no sign)."""
    control = pytest.importorskip("control")
    plant = _small_system()
    design = lqg(plant, np.eye(6), np.eye(2), W=np.eye(6), V=1e-2 * np.eye(2))
    ref = control.feedback(plant.to_control(), design.compensator.to_control(), sign=1)
    ours = np.sort_complex(design.closed_loop.eigenvalues())
    theirs = np.sort_complex(np.linalg.eigvals(ref.A))
    assert np.max(np.abs(ours - theirs)) < 1e-9 * np.max(np.abs(theirs))


def test_to_control_without_python_control_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "control", None)  # import control raises ImportError
    with pytest.raises(ImportError, match=r"pip install 'control>=0.10'"):
        StateSpace(**GOOD).to_control()


# ------------------------------------------------------------------------------ module contract
def _design_modules():
    return sorted((REPO / "design").rglob("*.py"))


@pytest.mark.parametrize("path", _design_modules(), ids=lambda p: str(p.relative_to(REPO)))
def test_no_private_names_imported_across_modules(path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    bad = [f"{node.module}.{alias.name}" for node in ast.walk(tree)
           if isinstance(node, ast.ImportFrom) and node.module
           and node.module.split(".")[0] in ("design", "ident")
           for alias in node.names if alias.name.startswith("_")]
    assert not bad, f"{path.name} imports private names {bad}"


def test_lazy_export_map_points_at_the_defining_modules():
    import design

    for name in design.__all__:
        obj = getattr(design, name)
        if inspect.isclass(obj) or inspect.isfunction(obj):
            module = importlib.import_module(obj.__module__)
            assert getattr(module, name) is obj
            assert name in module.__all__, f"{name} is not in {obj.__module__}.__all__"

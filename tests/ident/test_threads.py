"""BLAS thread limits (ident.foundation.threads) and the command line's use of them.

The thread counts are read back from the libraries themselves (threadpoolctl's
``threadpool_info``, which asks each loaded OpenBLAS/MKL/BLIS for its current count), not from
the module under test. Limits are checked against a count set to something else first (4), so
that a limit that did nothing, or a restore that did nothing, fails on any machine.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg  # noqa: F401  (scipy's own OpenBLAS, a second library beside numpy's)
from threadpoolctl import threadpool_info, threadpool_limits

import ident.cli
from design.cli import main
from ident.foundation.errors import InputError
from ident.foundation.threads import (
    BLAS_ENV_VARS,
    BLAS_THREADS_ENV,
    blas_threads,
    cli_blas_threads,
)

REPO = Path(__file__).resolve().parents[2]
_USER_VARS = (*BLAS_ENV_VARS, "OMP_NUM_THREADS", BLAS_THREADS_ENV)


def _blas_threads() -> list[int]:
    """The thread count of every loaded BLAS library, as the library reports it."""
    return [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]


@pytest.fixture
def clean_env(monkeypatch):
    for name in _USER_VARS:
        monkeypatch.delenv(name, raising=False)
    return monkeypatch


def test_the_limit_applies_inside_and_is_restored(clean_env):
    with threadpool_limits(limits=4, user_api="blas"):
        assert set(_blas_threads()) == {4}
        with blas_threads(1):
            assert set(_blas_threads()) == {1}
            assert all(os.environ[name] == "1" for name in BLAS_ENV_VARS)
            a = np.random.default_rng(0).standard_normal((30, 30))
            lam = np.linalg.eigvals(a)  # BLAS work on one thread gives the same answer
            assert np.allclose(np.sort_complex(lam), np.sort_complex(np.linalg.eigvals(a.T)))
        assert set(_blas_threads()) == {4}
    assert all(name not in os.environ for name in BLAS_ENV_VARS)


def test_the_environment_is_restored_after_an_exception(clean_env):
    clean_env.setenv("MKL_NUM_THREADS", "3")
    with threadpool_limits(limits=4, user_api="blas"):
        with pytest.raises(RuntimeError, match="inside"), blas_threads(2):
            assert set(_blas_threads()) == {2}
            raise RuntimeError("inside")
        assert set(_blas_threads()) == {4}
    assert os.environ["MKL_NUM_THREADS"] == "3"
    assert "OPENBLAS_NUM_THREADS" not in os.environ


def test_none_leaves_the_libraries_alone(clean_env):
    with threadpool_limits(limits=4, user_api="blas"), blas_threads(None):
        assert set(_blas_threads()) == {4}
        assert "OPENBLAS_NUM_THREADS" not in os.environ


@pytest.mark.parametrize("limit", [0, -1, 1.5, "1", True])
def test_a_bad_limit_is_refused(limit):
    with pytest.raises(InputError, match="limit: expected None or a whole number"), \
            blas_threads(limit):
        pass


_LOADED_INSIDE = """
import json, os, subprocess, sys
from ident.foundation.threads import blas_threads
assert "numpy" not in sys.modules
with blas_threads(1):
    untouched = "threadpoolctl" not in sys.modules  # nothing loaded to limit: not imported
    import numpy, scipy.linalg  # loaded inside: the environment variables set their count
    from threadpoolctl import threadpool_info
    inside = [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]
    child = subprocess.run([sys.executable, "-c",
                            "import os; print(os.environ.get('OPENBLAS_NUM_THREADS'))"],
                           capture_output=True, text=True, check=True).stdout.strip()
print(json.dumps({"inside": inside, "child": child, "untouched": untouched,
                  "after": os.environ.get("OPENBLAS_NUM_THREADS")}))
"""


def test_a_library_loaded_inside_and_a_child_process_get_the_limit():
    env = {k: v for k, v in os.environ.items() if k not in _USER_VARS}
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
    env["OPENBLAS_NUM_THREADS"] = "4"  # what the libraries would start with outside the block
    proc = subprocess.run([sys.executable, "-c", _LOADED_INSIDE], capture_output=True,
                          text=True, check=True, env=env, cwd=REPO)
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["inside"] and set(out["inside"]) == {1}  # numpy's and scipy's (pip wheels)
    assert out["child"] == "1"
    assert out["after"] == "4"
    assert out["untouched"]


@pytest.mark.parametrize(("env", "expected"), [
    ({}, 1),
    ({BLAS_THREADS_ENV: "3"}, 3),
    ({BLAS_THREADS_ENV: " 2 "}, 2),
    ({BLAS_THREADS_ENV: "0"}, None),
    ({"OPENBLAS_NUM_THREADS": "4"}, None),
    ({"OMP_NUM_THREADS": "2"}, None),
    ({"OPENBLAS_NUM_THREADS": ""}, 1),  # set but empty: not a choice
    ({"OPENBLAS_NUM_THREADS": "4", BLAS_THREADS_ENV: "1"}, 1),  # piezo's own variable wins
])
def test_cli_choice(env, expected):
    assert cli_blas_threads(env) == expected


@pytest.mark.parametrize("text", ["two", "-1", "1.5", ""])
def test_cli_choice_refuses_a_bad_setting(text):
    with pytest.raises(InputError, match=f"{BLAS_THREADS_ENV}: expected a whole number.*"
                       f"got {text!r}"):
        cli_blas_threads({BLAS_THREADS_ENV: text})


def _probe(seen: list[list[int]]):
    def command(args):
        seen.append(_blas_threads())
        return 0
    return command


@pytest.mark.parametrize(("env", "expected"), [({}, {1}), ({BLAS_THREADS_ENV: "2"}, {2}),
                                               ({BLAS_THREADS_ENV: "0"}, {4})])
def test_piezo_runs_its_command_with_the_limit(clean_env, tmp_path, env, expected):
    for name, value in env.items():
        clean_env.setenv(name, value)
    seen: list[list[int]] = []
    clean_env.setattr(ident.cli, "_cmd_beam", _probe(seen))
    with threadpool_limits(limits=4, user_api="blas"):
        assert main(["beam", str(tmp_path / "b.toml")]) == 0
        assert set(seen[0]) == expected
        assert set(_blas_threads()) == {4}  # and gives the libraries back


def test_piezo_refuses_a_bad_thread_setting(clean_env, tmp_path, piezo_error):
    clean_env.setenv(BLAS_THREADS_ENV, "many")
    clean_env.setattr(ident.cli, "_cmd_beam", _probe([]))
    line = piezo_error(["beam", str(tmp_path / "b.toml")])
    assert line == (f"piezo: error: environment variable {BLAS_THREADS_ENV}: expected a whole "
                    "number of BLAS threads (1, 2, ...; 0 for the BLAS library's default), got "
                    "'many'")

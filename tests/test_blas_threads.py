"""A lockstep trial runs its BLAS on one thread (experiments/blas_threads.py): split products wait for
descheduled workers on a busy 2-core machine."""

from __future__ import annotations

import ctypes
import os
import subprocess
import sys
from pathlib import Path

import pytest

from experiments.blas_threads import loaded_openblas_libraries

REPO = Path(__file__).resolve().parents[1]

_GETTERS = ("scipy_openblas_get_num_threads64_", "scipy_openblas_get_num_threads", "openblas_get_num_threads64_",
            "openblas_get_num_threads")


def _threads() -> list[int]:
    out = []
    for path in loaded_openblas_libraries():
        lib = ctypes.CDLL(path)
        getter = next((getattr(lib, n) for n in _GETTERS if hasattr(lib, n)), None)
        if getter is not None:
            out.append(int(getter()))
    return out


def _run(code: str, **env: str) -> str:
    clean = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}
    clean.update(env, PYTHONPATH=str(REPO))
    return subprocess.run([sys.executable, "-c", code], env=clean, check=True, capture_output=True,
                          text=True).stdout.strip()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/maps")
def test_a_lockstep_trial_sets_every_loaded_openblas_to_one_thread():
    code = ("import tests.test_blas_threads as t; from experiments.lockstep import LockstepTrial; "
            "from pathlib import Path; LockstepTrial(Path('configs/paper.toml'), seed=1); print(t._threads())")
    got = _run(code)
    if got == "[]":
        pytest.skip("numpy without OpenBLAS")
    assert set(eval(got)) == {1}     # noqa: S307 - our own output


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/maps")
def test_an_explicit_thread_count_in_the_environment_is_left_alone():
    code = ("import tests.test_blas_threads as t; from experiments.blas_threads import limit_blas_threads; "
            "print(limit_blas_threads(1))")
    assert _run(code, OPENBLAS_NUM_THREADS="2") == "0"

"""Shared test set-up: a new Taichi program per test that asks for one, the offline cache on, paths."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

import sph_taichi  # noqa: F401  (sets Taichi's quiet start-up defaults)

# Taichi's advanced IR passes took most of the time of compiling a scene's kernels; the tests' scenes are tiny,
# so they compile more than they step: from an empty kernel cache a test of a stage switch took 34 s without those
# passes and 133 s with them, and the whole suite 25.5 min (docs/benchmarks.md, section compile). The environment
# reaches every Taichi the tests start, the CLI and script runs in subprocesses too; runtime.advanced_optimization:
# null leaves it to this variable.
os.environ.setdefault("TI_ADVANCED_OPTIMIZATION", "0")

# A worker's resident set grew to about 0.6 GB, and a test's CLI or script processes add up to about 0.35 GB
# each (sampled every 5 s during a run of the suite on two workers): -n auto allows 1.5 GB of available memory
# per worker.
WORKER_BYTES = 1.5e9


def _usable_cores() -> int:
    """The cores this process may run on, also under a cgroup CPU quota (which os.cpu_count and the affinity
    mask do not see)."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    try:
        quota, period = Path("/sys/fs/cgroup/cpu.max").read_text().split()[:2]
        if quota != "max":
            cores = min(cores, max(1, -(-int(quota) // int(period))))
    except (OSError, ValueError):
        pass
    return max(1, cores)


def _available_bytes() -> float | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return float(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


@pytest.hookimpl(tryfirst=True, optionalhook=True)  # optional: pytest-xdist may be absent or off
def pytest_xdist_auto_num_workers(config):
    """-n auto (pyproject.toml): one worker per usable core, as many as the available memory holds at
    WORKER_BYTES each. PYTEST_XDIST_AUTO_NUM_WORKERS, where set, decides instead (pytest-xdist reads it)."""
    if os.environ.get("PYTEST_XDIST_AUTO_NUM_WORKERS"):
        return None
    workers = _usable_cores()
    avail = _available_bytes()
    if avail is not None:
        workers = min(workers, max(1, int(avail // WORKER_BYTES)))
    return workers


ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "configs"
DATA = ROOT.parent / "shared" / "data"


def data_file(name: str) -> Path:
    path = DATA / name
    if not path.is_file():
        pytest.skip(f"reference data {path} not found (../shared/data beside the project)")
    return path


# Each test that asks for Taichi gets a new Taichi program: the offline cache keys a kernel by the
# ids of its fields, which count up within a program, so in a shared program a test's simulation
# compiled its kernels even where another test had built the same structure; in a new program the
# ids start again and the kernels load from the cache (init: about 0.1 s).
@pytest.fixture
def ti64():
    """Taichi on the CPU in double precision, a new program for the test."""
    from sph_taichi.runtime import init_taichi

    return init_taichi("cpu", "f64", fresh=True)


@pytest.fixture
def ti64_exact():
    """Double precision with fast math off: kernels keep the IEEE order of their source, so two
    builds that differ only in compiled-out code give bit-identical results."""
    from sph_taichi.runtime import init_taichi

    return init_taichi("cpu", "f64", fast_math=False, fresh=True)


@pytest.fixture
def ti32():
    from sph_taichi.runtime import init_taichi

    return init_taichi("cpu", "f32", fresh=True)


def continuity_walk_at_dt_zero(solver) -> None:
    """One midpoint and continuity walk of ``solver`` with dt = 0 (the midpoints are the positions): the rates,
    the velocity gradient and mu_t of the particles as they stand, for tests that compare them with numpy sums."""
    import taichi as ti

    m = solver.prm[None]
    m.dt = 0.0
    solver.prm[None] = m

    @ti.kernel
    def walk():
        solver._midpoints()
        solver._continuity()

    walk()


def cubic_spline_grad_2d(r, h):
    """grad_a W_ab of the paper's 2D cubic spline (physics.md section 2) in numpy, rows r = x_a - x_b."""
    import numpy as np

    d = np.linalg.norm(r, axis=1)
    q = d / h
    dfdq = np.where(q <= 1.0, 2.0 * (1.0 - q) ** 2 - 0.5 * (2.0 - q) ** 2, -0.5 * (2.0 - q) ** 2)
    dfdq = np.where(q < 2.0, dfdq, 0.0)
    return (15.0 / (7.0 * np.pi * h**2) * dfdq / (h * d))[:, None] * r


def run_cli(*args, cwd=None, timeout=600):
    """The real command line in a fresh process; returns (exit code, stdout, stderr)."""
    env = dict(os.environ)
    env.setdefault("PYTHONUNBUFFERED", "1")
    proc = subprocess.run([sys.executable, "-m", "sph_taichi", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd or ROOT, env=env, timeout=timeout)
    return proc.returncode, proc.stdout, proc.stderr

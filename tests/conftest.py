"""Shared test set-up: one Taichi start per precision, the offline cache on, paths."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

import sph_taichi  # noqa: F401  (sets Taichi's quiet start-up defaults)

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "configs"
DATA = ROOT.parent / "shared" / "data"


def data_file(name: str) -> Path:
    path = DATA / name
    if not path.is_file():
        pytest.skip(f"reference data {path} not found (../shared/data beside the project)")
    return path


@pytest.fixture
def ti64():
    """Taichi on the CPU in double precision (re-initialised only when the setting changes)."""
    from sph_taichi.runtime import init_taichi

    return init_taichi("cpu", "f64")


@pytest.fixture
def ti64_exact():
    """Double precision with fast math off: kernels keep the IEEE order of their source, so two
    builds that differ only in compiled-out code give bit-identical results."""
    from sph_taichi.runtime import init_taichi

    return init_taichi("cpu", "f64", fast_math=False)


@pytest.fixture
def ti32():
    from sph_taichi.runtime import init_taichi

    return init_taichi("cpu", "f32")


def run_cli(*args, cwd=None, timeout=600):
    """The real command line in a fresh process; returns (exit code, stdout, stderr)."""
    env = dict(os.environ)
    env.setdefault("PYTHONUNBUFFERED", "1")
    proc = subprocess.run([sys.executable, "-m", "sph_taichi", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd or ROOT, env=env, timeout=timeout)
    return proc.returncode, proc.stdout, proc.stderr

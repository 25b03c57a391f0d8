"""The suite's own set-up: how many pytest-xdist workers -n auto starts."""
import conftest


def test_auto_workers_one_per_core_as_far_as_memory_allows(monkeypatch):
    monkeypatch.delenv("PYTEST_XDIST_AUTO_NUM_WORKERS", raising=False)
    monkeypatch.setattr(conftest, "_usable_cores", lambda: 16)
    monkeypatch.setattr(conftest, "_available_bytes", lambda: 24e9)
    assert conftest.pytest_xdist_auto_num_workers(None) == 16
    monkeypatch.setattr(conftest, "_available_bytes", lambda: 4e9)  # 1.5 GB per worker
    assert conftest.pytest_xdist_auto_num_workers(None) == 2
    monkeypatch.setattr(conftest, "_available_bytes", lambda: 0.5e9)  # never fewer than one
    assert conftest.pytest_xdist_auto_num_workers(None) == 1
    monkeypatch.setattr(conftest, "_available_bytes", lambda: None)  # no /proc/meminfo: the cores decide
    assert conftest.pytest_xdist_auto_num_workers(None) == 16


def test_auto_workers_leave_the_environment_variable_to_pytest_xdist(monkeypatch):
    monkeypatch.setenv("PYTEST_XDIST_AUTO_NUM_WORKERS", "3")
    assert conftest.pytest_xdist_auto_num_workers(None) is None


def test_usable_cores_are_at_least_one_and_at_most_the_affinity_mask():
    import os

    n = conftest._usable_cores()
    assert 1 <= n <= len(os.sched_getaffinity(0))


def test_the_suite_also_runs_without_pytest_xdist():
    """conftest's worker hook is optional: with the plugin off (and -n out of addopts) the tests still load."""
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "pytest", "-p", "no:xdist", "-o", "addopts=", "-q",
                           "-p", "no:cacheprovider", f"{conftest.ROOT / 'tests' / 'test_suite_setup.py'}::"
                           "test_auto_workers_leave_the_environment_variable_to_pytest_xdist"],
                          capture_output=True, text=True, cwd=conftest.ROOT, timeout=120)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "1 passed" in proc.stdout

"""Taichi start-up settings that the runs depend on."""
import os

import pytest
import taichi as ti


def test_offline_cache_holds_every_structure(ti32):
    """The kernel cache limit is raised from Taichi's 100 MB, which the test suite and the benchmark
    matrices outgrow (least-recently-used kernels evicted and compiled again)."""
    from sph_taichi.runtime import OFFLINE_CACHE_MAX_BYTES

    if "TI_OFFLINE_CACHE_MAX_SIZE_OF_FILES" in os.environ:
        pytest.skip("the limit is set from the environment")
    cfg = ti.lang.impl.current_cfg()
    assert cfg.offline_cache
    assert cfg.offline_cache_max_size_of_files == OFFLINE_CACHE_MAX_BYTES >= 1 << 30

"""Taichi start-up settings that the runs depend on."""
import taichi as ti


def test_offline_cache_holds_every_structure(monkeypatch):
    """The kernel cache limit is raised from Taichi's 100 MB, which the test suite and the benchmark
    matrices outgrow (least-recently-used kernels evicted and compiled again)."""
    from sph_taichi.runtime import OFFLINE_CACHE_MAX_BYTES, init_taichi

    monkeypatch.delenv("TI_OFFLINE_CACHE_MAX_SIZE_OF_FILES", raising=False)  # the override, tested below
    init_taichi("cpu", "f32", fresh=True)
    cfg = ti.lang.impl.current_cfg()
    assert cfg.offline_cache
    assert cfg.offline_cache_max_size_of_files == OFFLINE_CACHE_MAX_BYTES >= 1 << 30


def test_offline_cache_limit_can_be_set_from_the_environment(monkeypatch):
    from sph_taichi.runtime import init_taichi

    monkeypatch.setenv("TI_OFFLINE_CACHE_MAX_SIZE_OF_FILES", str(1536 << 20))
    init_taichi("cpu", "f32", fresh=True)
    assert ti.lang.impl.current_cfg().offline_cache_max_size_of_files == 1536 << 20  # (a C int: at most 2 GiB)


def test_advanced_ir_optimisation_follows_the_scene_or_else_the_environment(monkeypatch):
    """runtime.advanced_optimization reaches ti.init; null leaves it to TI_ADVANCED_OPTIMIZATION (which the test
    suite sets to 0) or to Taichi's default (on); a scene's Simulation keeps the running setting, as it keeps the
    backend and the threads."""
    from sph_taichi.config import load_scene
    from sph_taichi.runtime import ensure_taichi, init_taichi

    from conftest import CONFIGS

    monkeypatch.setenv("TI_ADVANCED_OPTIMIZATION", "0")  # the suite's environment, whatever the shell's
    scene = load_scene(CONFIGS / "hydrostatic.yaml", check_geometry=False)
    assert scene.runtime.advanced_optimization is None
    init_taichi("cpu", "f32", fresh=True, advanced_optimization=scene.runtime.advanced_optimization)
    assert ti.lang.impl.current_cfg().advanced_optimization is False  # the environment's setting
    monkeypatch.delenv("TI_ADVANCED_OPTIMIZATION")
    init_taichi("cpu", "f32", fresh=True)
    assert ti.lang.impl.current_cfg().advanced_optimization is True  # Taichi's default
    monkeypatch.setenv("TI_ADVANCED_OPTIMIZATION", "0")
    scene = load_scene(CONFIGS / "hydrostatic.yaml", ["runtime.advanced_optimization=true"], check_geometry=False)
    init_taichi("cpu", "f32", fresh=True, advanced_optimization=scene.runtime.advanced_optimization)
    assert ti.lang.impl.current_cfg().advanced_optimization is True  # the scene's setting wins
    ensure_taichi("cpu", "f64")  # a restart for another precision keeps it
    assert ti.lang.impl.current_cfg().advanced_optimization is True
    init_taichi("cpu", "f32", fresh=True)  # leave the suite's setting to the tests after this one
    assert ti.lang.impl.current_cfg().advanced_optimization is False

"""Taichi start-up settings that the runs depend on."""
import pytest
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


@ti.func
def _half(x):
    return 0.5 * x


@ti.kernel
def _halves(a: ti.types.ndarray(), out: ti.types.ndarray()):
    for i in a:
        out[i] = _half(a[i]) + _half(_half(a[i]))


@ti.kernel
def _broken(a: ti.types.ndarray()):
    for i in a:
        a[i] = _half(no_such_name)  # noqa: F821


def _cache_files(folder):
    return sorted(p.name for p in folder.rglob("*") if p.is_file())


def test_light_frontend_builds_the_kernels_that_taichis_front_end_builds(tmp_path, monkeypatch):
    """The light front end (shorter error excerpts, each source read once) makes the same IR: a kernel that
    Taichi's own front end compiled into an empty offline cache loads from it, and nothing is added."""
    import numpy as np

    from sph_taichi.runtime import init_taichi, light_frontend

    monkeypatch.setenv("TI_OFFLINE_CACHE_FILE_PATH", str(tmp_path / "cache"))
    a = np.arange(8, dtype=np.float32)
    out = np.zeros_like(a)
    assert init_taichi("cpu", "f32", fresh=True)["light_frontend"]
    assert not light_frontend(False)  # Taichi's own front end for the first build
    _halves(a, out)
    np.testing.assert_array_equal(out, 0.75 * a)
    init_taichi("cpu", "f32", fresh=True)  # a new program (the cache written), the light front end again
    taichis = _cache_files(tmp_path / "cache")
    assert taichis
    out[:] = 0
    _halves(a, out)
    np.testing.assert_array_equal(out, 0.75 * a)
    init_taichi("cpu", "f32", fresh=True)
    assert _cache_files(tmp_path / "cache") == taichis


def test_light_frontend_errors_name_file_line_and_source_and_debug_keeps_taichis_carets():
    import numpy as np

    from sph_taichi.runtime import init_taichi

    line = next(i for i, text in enumerate(open(__file__), 1) if "_half(no_such_name)" in text)
    a = np.zeros(4, dtype=np.float32)
    messages = {}
    for debug in (False, True):
        rt = init_taichi("cpu", "f32", fresh=True, debug=debug)
        assert rt["light_frontend"] is not debug
        with pytest.raises(ti.TaichiCompilationError) as err:
            _broken(a)
        messages[debug] = str(err.value)
        assert f'test_runtime.py", line {line}, in _broken' in messages[debug]
        assert "a[i] = _half(no_such_name)" in messages[debug] and "no_such_name" in messages[debug]
    assert "^" not in messages[False] and "^^^" in messages[True]  # Taichi's caret line only in debug
    init_taichi("cpu", "f32", fresh=True)  # leave the light front end to the tests after this one

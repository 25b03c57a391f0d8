"""Taichi start-up: backend, precision, CPU threads and the offline kernel cache."""
import contextlib
import io
import os
import warnings

import taichi as ti

ARCHES = {"cpu": "cpu", "gpu": "gpu", "cuda": "cuda", "vulkan": "vulkan", "metal": "metal"}
_current: dict | None = None
# Taichi's offline cache keeps 100 MB of compiled kernels by default and then drops the least
# recently used quarter. Every structure of the solver (dimension, kernel, phases, switches, walk)
# compiles its own tasks, a few MB together, so the test suite or a benchmark matrix outgrew it,
# evicted kernels it needed again and recompiled them (tens of seconds each). 1 GiB holds them all;
# TI_OFFLINE_CACHE_MAX_SIZE_OF_FILES (bytes) overrides it.
OFFLINE_CACHE_MAX_BYTES = 1 << 30


def _arch_name(arch) -> str:
    return str(arch).split(".")[-1]


def init_taichi(arch: str = "cpu", precision: str = "f32", threads: int | None = None,
                offline_cache: bool = True, debug: bool = False, fast_math: bool = True,
                fresh: bool = False, advanced_optimization: bool | None = None) -> dict:
    """Initialise Taichi once per (arch, precision, threads, fast_math); return what is running.

    ``fresh`` starts a new Taichi program even if the settings are those running. The offline
    cache's key of a kernel includes the ids of the fields it uses, which count up in a program,
    so the second simulation of a structure in one program compiles its kernels again; in a new
    program the ids start again and the kernels load from the cache (the test suite starts one
    per test).

    ``fast_math`` lets the compiler reorder floating-point operations. Off, every kernel keeps
    the IEEE order of its source, so two builds that differ only in compiled-out code give
    bit-identical results (with it on they agree to round-off only).

    ``advanced_optimization`` runs Taichi's advanced IR passes before LLVM's; None leaves it to Taichi
    (on, or TI_ADVANCED_OPTIMIZATION from the environment, which the test suite sets to 0). Off, kernels
    compile in about half the time and the step takes 10 to 12 % longer (docs/benchmarks.md, section
    compile); LLVM's optimisation runs either way.

    ``gpu`` picks the best available GPU backend and falls back to the CPU with a warning.
    Re-initialising with other settings resets Taichi (fields and kernels are lost), so a
    process keeps one setting unless it asks for another.
    """
    global _current
    want = {"arch": arch, "precision": precision, "threads": threads, "offline_cache": offline_cache,
            "debug": debug, "fast_math": fast_math, "advanced_optimization": advanced_optimization}
    if _current is not None and _current["requested"] == want and not fresh:
        return _current
    fp = ti.f32 if precision == "f32" else ti.f64
    kwargs = dict(default_fp=fp, offline_cache=offline_cache, debug=debug, fast_math=fast_math,
                  random_seed=0)
    if advanced_optimization is not None:
        kwargs["advanced_optimization"] = bool(advanced_optimization)
    if threads:
        kwargs["cpu_max_num_threads"] = int(threads)
    if offline_cache and "TI_OFFLINE_CACHE_MAX_SIZE_OF_FILES" not in os.environ:
        kwargs["offline_cache_max_size_of_files"] = OFFLINE_CACHE_MAX_BYTES
    target = getattr(ti, ARCHES[arch])
    with contextlib.redirect_stdout(io.StringIO()):  # Taichi prints its start-up line
        ti.init(arch=target, **kwargs)
    running = _arch_name(ti.lang.impl.current_cfg().arch)
    if arch != "cpu" and running in ("x64", "arm64"):
        warnings.warn(f"runtime.arch = {arch!r}: no usable GPU backend found, running on the CPU",
                      RuntimeWarning, stacklevel=2)
    _current = {"requested": want, "arch": running, "precision": precision,
                "threads": threads or os.cpu_count(), "taichi": ".".join(map(str, ti.__version__))}
    return _current


def ensure_taichi(arch: str = "cpu", precision: str = "f32", threads: int | None = None,
                  offline_cache: bool = True, fast_math: bool = True,
                  advanced_optimization: bool | None = None) -> dict:
    """Start Taichi if it is not running, or restart it if its precision differs from
    ``precision`` (fields are typed by it). A running backend and thread count are kept."""
    if _current is not None and _current["precision"] == precision:
        return _current
    if _current is not None:
        req = _current["requested"]
        arch, threads, offline_cache = req["arch"], req["threads"], req["offline_cache"]
        fast_math = req["fast_math"]
        advanced_optimization = req["advanced_optimization"]
    return init_taichi(arch, precision, threads, offline_cache, fast_math=fast_math,
                       advanced_optimization=advanced_optimization)


_libc = None


def release_free_memory(collect: bool = True) -> None:
    """Hand the heap memory that was freed (the scene build's float64 arrays, the
    full-capacity copies that load the fields or take a frame) back to the operating system,
    so that the resident size of a long run is what it holds. glibc only; a no-op elsewhere."""
    global _libc
    import gc

    if collect:
        gc.collect()
    if _libc is None:
        import ctypes

        try:
            _libc = ctypes.CDLL("libc.so.6").malloc_trim
        except (OSError, AttributeError):
            _libc = False
    if _libc:
        _libc(0)

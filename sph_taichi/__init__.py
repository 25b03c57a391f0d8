"""sph_taichi: two-phase weakly compressible SPH (Nakayama et al.) with Taichi kernels."""
import os

# Taichi prints a banner on import; the driver prints its own summary instead.
os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "False")
os.environ.setdefault("TI_LOG_LEVEL", "warn")

__version__ = "0.1.0"

"""Scene geometry -> numpy particle sets (no Taichi here)."""
from .build import ParticleSet, build_particles

__all__ = ["ParticleSet", "build_particles"]

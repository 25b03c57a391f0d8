"""Scene -> numpy particle set: fluid blocks on the dx lattice, wall layers behind every
solid surface, initial density from the hydrostatic pressure. No Taichi here.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config.schema import Scene
from ..params import Params
from ..physics.eos import tait_density_np
from ..state import FLUID, FREE_SLIP, KIND_NAMES, NO_SLIP, WALL
from .geometry import grid_points, lattice_1d, make_solid


@dataclass
class ParticleSet:
    x: np.ndarray
    v: np.ndarray
    rho: np.ndarray
    phase: np.ndarray
    kind: np.ndarray
    slip: np.ndarray
    id: np.ndarray

    def arrays(self) -> dict[str, np.ndarray]:
        return dict(x=self.x, v=self.v, rho=self.rho, phase=self.phase, kind=self.kind, slip=self.slip,
                    id=self.id)

    def __len__(self) -> int:
        return len(self.x)

    def counts(self, phase_names) -> dict[str, int]:
        out = {"total": int(len(self.x))}
        for k, name in KIND_NAMES.items():
            out[name] = int(np.sum(self.kind == k))
        for i, name in enumerate(phase_names):
            out[f"fluid_{name}"] = int(np.sum((self.kind == FLUID) & (self.phase == i)))
        return out


def solids_of(scene: Scene, params: Params):
    return [make_solid(s, params.wall_thickness, i) for i, s in enumerate(scene.solids)]


def min_solid_distance(solids, points: np.ndarray) -> np.ndarray:
    d = np.full(len(points), np.inf)
    for s in solids:
        d = np.minimum(d, s.sdf(points))
    return d


def hydrostatic_density(points, top_along_up, up, gmag, phase) -> np.ndarray:
    depth = np.maximum(top_along_up - points @ up, 0.0)
    p = phase.rho0 * gmag * depth
    return tait_density_np(p, phase.rho0, phase.B, phase.gamma)


def build_particles(scene: Scene, params: Params) -> ParticleSet:
    dim, dx = scene.dim, params.dx
    solids = solids_of(scene, params)
    g = np.asarray(params.gravity, float)
    gmag = float(np.linalg.norm(g))
    up = -g / gmag if gmag > 0 else np.zeros(dim)

    xs, vs, rhos, phases = [], [], [], []
    placed_boxes: list[tuple[np.ndarray, np.ndarray]] = []
    for block in scene.fluids:
        lo = np.asarray(block.min, float)
        size = np.asarray(block.size, float)
        pts = grid_points([lattice_1d(lo[a], size[a], dx) for a in range(dim)])
        keep = np.ones(len(pts), bool)
        if solids:
            keep &= min_solid_distance(solids, pts) >= 0.5 * dx * (1.0 - 1e-6)
        for blo, bhi in placed_boxes:  # earlier blocks win where blocks overlap
            keep &= ~np.all((pts >= blo) & (pts < bhi), axis=1)
        pts = pts[keep]
        placed_boxes.append((lo, lo + size))
        k = params.phase_index(block.phase)
        ph = params.phases[k]
        if block.pressure == "hydrostatic" and gmag > 0:
            corners = grid_points([np.array([lo[a], lo[a] + size[a]]) for a in range(dim)])
            rho = hydrostatic_density(pts, float((corners @ up).max()), up, gmag, ph)
        else:
            rho = np.full(len(pts), ph.rho0)
        vel = np.zeros((len(pts), dim))
        if block.velocity is not None:
            vel[:] = np.asarray(block.velocity, float)
        xs.append(pts)
        vs.append(vel)
        rhos.append(rho)
        phases.append(np.full(len(pts), k))
    n_fluid = sum(len(p) for p in xs)

    wall_x, wall_slip = [], []
    for i, solid in enumerate(solids):
        pts = solid.wall_points(dx, params.wall_thickness)
        if i > 0 and len(pts):  # solids listed earlier own shared space
            keep = np.ones(len(pts), bool)
            for other in solids[:i]:
                keep &= other.sdf(pts) >= 0.0
            pts = pts[keep]
        wall_x.append(pts)
        cond = scene.solids[i].condition
        wall_slip.append(np.full(len(pts), FREE_SLIP if cond == "free_slip" else NO_SLIP))
    n_wall = sum(len(p) for p in wall_x)

    x = np.concatenate(xs + wall_x) if (xs or wall_x) else np.zeros((0, dim))
    n = len(x)
    rho0_wall = params.phases[0].rho0
    v = np.concatenate(vs + [np.zeros((n_wall, dim))])
    rho = np.concatenate(rhos + [np.full(n_wall, rho0_wall)])
    phase = np.concatenate(phases + [np.zeros(n_wall, int)]).astype(np.uint8)
    kind = np.concatenate([np.full(n_fluid, FLUID), np.full(n_wall, WALL)]).astype(np.uint8)
    slip = np.concatenate([np.zeros(n_fluid, int)] + wall_slip).astype(np.uint8)
    return ParticleSet(x=x, v=v, rho=rho, phase=phase, kind=kind, slip=slip, id=np.arange(n, dtype=np.int32))

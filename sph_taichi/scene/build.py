"""Scene -> numpy particle set: fluid blocks on the dx lattice, air seeded around the water
and in boxes, wall layers behind every solid surface, initial density from the weight of
the fluid above. No Taichi here.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..config.schema import Scene
from ..params import Params
from ..physics.eos import tait_density_np
from ..state import FLUID, FREE_SLIP, INFLOW, KIND_NAMES, NO_SLIP, OUTFLOW, WALL
from .expr import evaluate
from .geometry import box_sdf, grid_points, lattice_1d, make_solid


@dataclass(frozen=True)
class DistanceRaster:
    """Distance to the nearest wetted solid surface (0 inside a solid) at the nodes
    origin + spacing * index; ``values`` has one axis per dimension."""

    origin: tuple[float, ...]
    spacing: float
    values: np.ndarray


@dataclass
class ParticleSet:
    x: np.ndarray
    v: np.ndarray
    rho: np.ndarray
    phase: np.ndarray
    kind: np.ndarray
    slip: np.ndarray
    id: np.ndarray
    inflow_rows: dict | None = None  # per lattice row of the inflow region: y, u, rho, phase, cursor
    block_counts: list | None = None  # per fluid block of the scene: the particles it placed
    # per particle, for wall particles: signed distance to the solid surface (negative inside)
    # and the unit outward normal there (zeros for fluid); used by numerics.wall_clearance
    wall_sdf: np.ndarray | None = None
    wall_normal: np.ndarray | None = None
    # the distance to the nearest solid surface on a raster over the set (numerics.sgs.mixing_length)
    wall_distance: DistanceRaster | None = None

    def arrays(self) -> dict[str, np.ndarray]:
        out = dict(x=self.x, v=self.v, rho=self.rho, phase=self.phase, kind=self.kind, slip=self.slip,
                   id=self.id)
        if self.wall_sdf is not None:
            out["wall_sdf"], out["wall_normal"] = self.wall_sdf, self.wall_normal
        return out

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


def surface_distance(solids, points: np.ndarray) -> np.ndarray:
    """Signed distance of each point to the wetted surface of the solids (negative inside)."""
    d = np.full(len(points), np.inf)
    for s in solids:
        d = np.minimum(d, s.surface_sdf(points))
    return d


def wall_distance_raster(solids, points: np.ndarray, margin: float, spacing: float) -> DistanceRaster:
    """The distance to the nearest wetted solid surface (0 inside the solids) on nodes ``spacing``
    apart over the bounding box of ``points`` widened by ``margin``; looked up by (bi)linear
    interpolation and clamped at the box's edges. The interpolation is exact where the distance is
    linear over a cell (a plane face) and, since the distance is 1-Lipschitz, off by at most
    sqrt(dim) / 2 spacings anywhere (at corners, where the nearest feature changes)."""
    lo = points.min(axis=0) - margin
    hi = points.max(axis=0) + margin
    axes = [lo[a] + spacing * np.arange(int(np.ceil((hi[a] - lo[a]) / spacing)) + 1) for a in range(len(lo))]
    nodes = grid_points(axes)
    d = np.full(len(nodes), np.inf)
    for s in solids:  # a tank's open sides are no surface
        wetted = getattr(s, "wetted_distance", None)
        d = np.minimum(d, wetted(nodes) if wetted else np.abs(s.surface_sdf(nodes)))
    d[min_solid_distance(solids, nodes) < 0.0] = 0.0
    return DistanceRaster(tuple(float(v) for v in lo), float(spacing), d.reshape([len(ax) for ax in axes]))


def attach_geometry(particles: ParticleSet, solids, params: Params) -> None:
    """What the solver needs of the solids beyond the wall particles: the wall particles' surface frame
    (numerics.wall_clearance) and the distance raster of the mixing length (numerics.sgs.mixing_length)."""
    if params.wall_clearance > 0.0 and np.any(particles.kind == WALL):
        attach_surface_frame(particles, solids, params.dx)
    if params.sgs and params.sgs_mixing_length is not None:
        particles.wall_distance = wall_distance_raster(solids, np.asarray(particles.x, float), params.support,
                                                       0.5 * params.dx)


def surface_frame(solids, points: np.ndarray, dx: float) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance of each point to the wetted surface of the solids (negative inside) and
    the unit normal of that distance field (pointing out of the solid), by central differences.
    Where two faces are equally near (a corner), the normal is their bisector."""
    sd = surface_distance(solids, points)
    dim = points.shape[1]
    grad = np.zeros_like(points, dtype=float)
    eps = 1e-3 * dx
    for a in range(dim):
        e = np.zeros(dim)
        e[a] = eps
        grad[:, a] = (surface_distance(solids, points + e) - surface_distance(solids, points - e)) / (2 * eps)
    norm = np.linalg.norm(grad, axis=1)
    tie = norm < 1e-6  # midway between two opposite faces: either will do, take the forward one
    if np.any(tie):
        for a in range(dim):
            e = np.zeros(dim)
            e[a] = eps
            grad[tie, a] = (surface_distance(solids, points[tie] + e) - sd[tie]) / eps
        norm = np.linalg.norm(grad, axis=1)
    bad = norm < 1e-6
    if np.any(bad):
        raise ValueError(f"{int(bad.sum())} wall particles have no surface normal (first at {points[bad][0]})")
    return sd, grad / norm[:, None]


def attach_surface_frame(particles: ParticleSet, solids, dx: float) -> None:
    """Give the wall particles of a set their surface frame (numerics.wall_clearance); fluid rows
    get zeros."""
    wall = particles.kind == WALL
    sd, normal = surface_frame(solids, np.asarray(particles.x[wall], float), dx)
    particles.wall_sdf = np.zeros(len(particles.x))
    particles.wall_normal = np.zeros((len(particles.x), particles.x.shape[1]))
    particles.wall_sdf[wall], particles.wall_normal[wall] = sd, normal


class Lattice:
    """Points placed so far, keyed by their cell on one reference lattice: a new point on the
    same lattice is a duplicate exactly when it lands on an occupied node."""

    def __init__(self, origin: np.ndarray, dx: float):
        self.origin = np.asarray(origin, float)
        self.dx = dx
        self.keys: set[tuple] = set()

    def _keys(self, pts):
        return [tuple(k) for k in np.floor((pts - self.origin) / self.dx).astype(np.int64)]

    def free(self, pts: np.ndarray) -> np.ndarray:
        return np.array([k not in self.keys for k in self._keys(pts)], bool) if len(pts) else np.zeros(0, bool)

    def add(self, pts: np.ndarray) -> None:
        self.keys.update(self._keys(pts))


def hydrostatic_pressure(x: np.ndarray, rho0: np.ndarray, gravity, dx: float) -> np.ndarray:
    """Weight of the fluid above each particle: sum of rho0 g dx over the particles above it in
    its lattice column (half its own), restarting at every free surface (a gap > 1.5 dx)."""
    g = np.asarray(gravity, float)
    gmag = float(np.linalg.norm(g))
    n, dim = x.shape
    if gmag == 0 or n == 0:
        return np.zeros(n)
    up = -g / gmag
    height = x @ up
    lateral = x - np.outer(height, up)
    col = np.round(lateral / (0.5 * dx)).astype(np.int64)
    keys = [col[:, a] for a in range(dim)]
    order = np.lexsort([-height] + keys[::-1])
    h_sorted = height[order]
    c_sorted = col[order]
    new_col = np.ones(n, bool)
    new_col[1:] = np.any(c_sorted[1:] != c_sorted[:-1], axis=1)
    gap = np.zeros(n)
    gap[1:] = h_sorted[:-1] - h_sorted[1:]
    start = new_col | (gap > 1.5 * dx)
    weight = rho0[order] * gmag * dx
    csum = np.cumsum(weight)
    run_start = np.maximum.accumulate(np.where(start, np.arange(n), 0))
    before = np.where(run_start > 0, csum[run_start - 1], 0.0)
    p_sorted = csum - before - 0.5 * weight
    p = np.empty(n)
    p[order] = p_sorted
    return p


def _block_points(block, dim: int, dx: float) -> np.ndarray:
    lo = np.asarray(block.min, float)
    size = np.asarray(block.size, float)
    pts = grid_points([lattice_1d(lo[a], size[a], dx) for a in range(dim)])
    if block.where:
        pts = pts[evaluate(block.where, pts)]
    return pts


def periodic_images(x: np.ndarray, params: Params, reach: float) -> np.ndarray:
    """``x`` and the images one period away, along each periodic axis of ``params`` (and across both where two
    are), of its points within ``reach`` of a periodic face: the points that the periodic re-entry (x - L e_a + s
    on leaving the max face) maps onto them, near the other face."""
    out = np.asarray(x, float)
    for a, shift in params.periodic.items():
        lo, hi = params.domain_lo[a], params.domain_hi[a]
        step = np.asarray(shift, float).copy()
        step[a] -= hi - lo  # re-entry moves by step = s - L e_a
        near_hi, near_lo = out[out[:, a] > hi - reach], out[out[:, a] < lo + reach]
        out = np.concatenate([out, near_hi + step, near_lo - step])
    return out


def _wrapped_positions(pts: np.ndarray, params: Params) -> np.ndarray:
    """``pts`` moved into the domain along its periodic axes by the re-entry (the solver's wrap)."""
    y = np.array(pts, float)
    for a, shift in params.periodic.items():
        s = np.asarray(shift, float)
        L = params.domain_hi[a] - params.domain_lo[a]
        hi, lo = y[:, a] >= params.domain_hi[a], y[:, a] < params.domain_lo[a]
        y[hi] += s
        y[hi, a] -= L
        y[lo] -= s
        y[lo, a] += L
    return y


def _air_points(scene: Scene, params: Params, solids, fluid_x: np.ndarray, fluid_phase: np.ndarray,
                lattice: Lattice, air_k: int) -> np.ndarray:
    """Air on the water's lattice: a band of the given thickness around every non-air block,
    and the named boxes; never in solids, other fluid, the inflow region (whose rows the inflow sets) or
    outside the domain ``params`` were derived for (the first stage's: with its inflow and outflow regions,
    where a stepped channel's column and last cavity lie). On a periodic axis of that stage the band reaches
    across the seam: its points beyond a periodic face re-enter at the other, and the water's distance is taken
    across it."""
    air = scene.air
    dim, dx = scene.dim, params.dx
    band = air.band_m if air.band_m is not None else (air.band_h or 0.0) * params.h
    lo_dom, hi_dom = np.asarray(params.domain_lo, float), np.asarray(params.domain_hi, float)
    liquid = fluid_x[fluid_phase != air_k]
    # distances to the water across a periodic seam too: the water's images one period away
    # (the band's candidates reach band + 2 dx past a face, and look band + dx farther)
    tree = cKDTree(periodic_images(liquid, params, 2.0 * band + 4.0 * dx)) if len(liquid) else None
    candidates = []
    if band > 0 and tree is not None:
        for block in scene.fluids:
            if params.phase_index(block.phase) == air_k:
                continue
            lo = np.asarray(block.min, float)
            hi = lo + np.asarray(block.size, float)
            n_lo = np.ceil(band / dx) + 1
            axes = []
            for a in range(dim):
                k0 = -int(n_lo)
                k1 = int(np.ceil((hi[a] - lo[a]) / dx + n_lo))
                axes.append(lo[a] + (np.arange(k0, k1) + 0.5) * dx)
            pts = grid_points(axes)
            d, _ = tree.query(pts, distance_upper_bound=band + dx)
            # within the band of the water surface (dx/2 beyond the outermost water particle)
            candidates.append(pts[(d > 0.5 * dx) & (d <= band + 0.5 * dx + 1e-9 * dx)])
    for box in air.boxes:
        blo = np.asarray(box.min, float)
        bhi = blo + np.asarray(box.size, float)
        first = np.ceil((blo - lattice.origin) / dx - 0.5 - 1e-9)
        last = np.floor((bhi - lattice.origin) / dx - 0.5 + 1e-9)
        axes = [lattice.origin[a] + (np.arange(first[a], last[a] + 1) + 0.5) * dx for a in range(dim)]
        pts = grid_points(axes)
        if tree is not None and len(pts):
            d, _ = tree.query(pts, distance_upper_bound=dx)
            pts = pts[d > 0.5 * dx]
        candidates.append(pts)
    if not candidates:
        return np.zeros((0, dim))
    pts = np.concatenate(candidates)
    moved = _wrapped_positions(pts, params)  # a band reaching across a periodic seam goes on at the other side
    wrapped = np.any(moved != pts, axis=1)
    pts = moved
    keep = np.all((pts >= lo_dom) & (pts <= hi_dom), axis=1)
    if params.inflow is not None:
        # the inflow region's rows are the boundary condition's alone: with no air_phase the nodes above the
        # depth stay empty (air there would be free fluid over the prescribed water, neither injected nor set)
        in_lo, in_hi = np.asarray(params.inflow["lo"], float), np.asarray(params.inflow["hi"], float)
        keep &= ~np.all((pts >= in_lo) & (pts <= in_hi), axis=1)
    if solids:
        keep &= min_solid_distance(solids, pts) >= 0.5 * dx * (1.0 - 1e-6)
    pts, wrapped = pts[keep], wrapped[keep]
    free = lattice.free(pts)
    pts, wrapped = pts[free], wrapped[free]
    # bands of neighbouring blocks and the boxes overlap: keep the first point of each node
    _, first_idx = np.unique(np.floor((pts - lattice.origin) / dx).astype(np.int64), axis=0, return_index=True)
    first_idx = np.sort(first_idx)
    pts, wrapped = pts[first_idx], wrapped[first_idx]
    if wrapped.any():
        # a shift that is no whole number of dx puts the wrapped points off the lattice: one closer than dx/2 to
        # another air point goes
        near = cKDTree(pts).query_pairs(0.5 * dx * (1.0 - 1e-6), output_type="ndarray")
        drop = np.zeros(len(pts), bool)
        for i, j in near:
            drop[j if wrapped[j] else i] = True
        pts = pts[~drop]
    lattice.add(pts)
    return pts


def inflow_region(scene: Scene, params: Params):
    """Lattice of the inflow region, its rows' phase and speed, and the region's particles."""
    reg = scene.boundaries.inflow
    dx = params.dx
    lo = np.asarray(reg.min, float)
    size = np.asarray(reg.size, float)
    xs = lattice_1d(lo[0], size[0], dx)
    ys = lattice_1d(lo[1], size[1], dx)
    y_rel = ys - lo[1]
    names = [p.name for p in params.phases]
    water = names.index(reg.water_phase)
    air = names.index(reg.air_phase) if reg.air_phase else -1
    phase = np.where(y_rel < reg.depth, water, air)
    U, d = reg.velocity, reg.depth
    if reg.profile:
        from .expr import evaluate_value

        # the air rows above the depth at the surface speed u(d)
        u = evaluate_value(reg.profile, {"y": np.minimum(y_rel, d), "d": d, "U": U})
    else:
        u = np.full(len(ys), U)
    keep = phase >= 0
    pts = grid_points([xs, ys[keep]])
    row_of = np.tile(np.arange(keep.sum()), len(xs))
    return {"xs": xs, "ys": ys[keep], "u": u[keep], "phase": phase[keep], "points": pts, "row_of": row_of}


def build_particles(scene: Scene, params: Params) -> ParticleSet:
    dim, dx = scene.dim, params.dx
    solids = solids_of(scene, params)
    lattice = Lattice(np.asarray(scene.fluids[0].min, float), dx)

    xs, vs, phases, hydro = [], [], [], []
    for block in scene.fluids:
        pts = _block_points(block, dim, dx)
        keep = np.ones(len(pts), bool)
        if solids:
            keep &= min_solid_distance(solids, pts) >= 0.5 * dx * (1.0 - 1e-6)
        keep &= lattice.free(pts)  # earlier blocks win where blocks overlap
        pts = pts[keep]
        lattice.add(pts)
        vel = np.zeros((len(pts), dim))
        if block.velocity is not None:
            vel[:] = np.asarray(block.velocity, float)
        xs.append(pts)
        vs.append(vel)
        phases.append(np.full(len(pts), params.phase_index(block.phase)))
        hydro.append(np.full(len(pts), block.pressure == "hydrostatic"))
    block_counts = [len(pts) for pts in xs]
    inflow = None
    if params.inflow is not None:
        inflow = inflow_region(scene, params)
        xs.append(inflow["points"])
        vel = np.zeros((len(inflow["points"]), dim))
        vel[:, 0] = inflow["u"][inflow["row_of"]]
        vs.append(vel)
        phases.append(inflow["phase"][inflow["row_of"]])
        hydro.append(np.ones(len(inflow["points"]), bool))
        lattice.add(inflow["points"])
    if scene.air is not None:
        air_k = params.phase_index(scene.air.phase)
        pts = _air_points(scene, params, solids, np.concatenate(xs), np.concatenate(phases), lattice, air_k)
        xs.append(pts)
        vs.append(np.zeros((len(pts), dim)))
        phases.append(np.full(len(pts), air_k))
        hydro.append(np.ones(len(pts), bool))
    x_f = np.concatenate(xs)
    phase_f = np.concatenate(phases).astype(np.int64)
    rho0 = np.array([p.rho0 for p in params.phases])[phase_f]
    p = hydrostatic_pressure(x_f, rho0, params.gravity, dx)
    p = np.where(np.concatenate(hydro), p, 0.0)
    rho_f = np.empty(len(x_f))
    for k, ph in enumerate(params.phases):
        sel = phase_f == k
        rho_f[sel] = tait_density_np(p[sel], ph.rho0, ph.B, ph.gamma)
    n_fluid = len(x_f)
    kind_f = np.full(n_fluid, FLUID)
    if params.outflow is not None:  # fluid placed in the outflow region starts as outflow
        kind_f[x_f[:, 0] >= params.outflow["lo"][0]] = OUTFLOW
    rows = None
    if inflow is not None:
        start = sum(len(a) for a in xs[: len(scene.fluids)])
        sl = slice(start, start + len(inflow["points"]))
        kind_f[sl] = INFLOW
        row_rho = np.zeros(len(inflow["ys"]))
        row_rho[inflow["row_of"]] = rho_f[sl]
        rows = {"y": inflow["ys"], "u": inflow["u"], "rho": row_rho, "phase": inflow["phase"],
                "cursor": np.zeros(len(inflow["ys"]))}

    wall_x, wall_slip, wall_v = [], [], []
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
        u_wall = np.zeros((len(pts), dim))
        if scene.solids[i].velocity is not None:  # a sliding wall: its particles carry the surface's velocity
            u_wall[:] = np.asarray(scene.solids[i].velocity, float)
        wall_v.append(u_wall)
    n_wall = sum(len(w) for w in wall_x)

    x = np.concatenate([x_f] + wall_x) if wall_x else x_f
    n = len(x)
    v = np.concatenate(vs + wall_v) if wall_v else np.concatenate(vs)
    rho = np.concatenate([rho_f, np.full(n_wall, params.phases[0].rho0)])
    phase = np.concatenate([phase_f, np.zeros(n_wall, np.int64)]).astype(np.uint8)
    kind = np.concatenate([kind_f, np.full(n_wall, WALL)]).astype(np.uint8)
    slip = np.concatenate([np.zeros(n_fluid, int)] + wall_slip).astype(np.uint8)
    out = ParticleSet(x=x, v=v, rho=rho, phase=phase, kind=kind, slip=slip, id=np.arange(n, dtype=np.int32),
                      inflow_rows=rows, block_counts=block_counts)
    attach_geometry(out, solids, params)
    return out


__all__ = ["ParticleSet", "build_particles", "box_sdf", "hydrostatic_pressure"]

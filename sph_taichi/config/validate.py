"""Checks that need several keys at once: vector lengths, names, geometry.

Each problem is "dotted.key: message (got VALUE)". Geometry is checked only once the
structure is sound, since it needs the derived numbers (h, wall thickness).
"""
from __future__ import annotations

import math
import os
import re
from pathlib import Path

import numpy as np

from .schema import Render, Scene


def _vec_problems(scene: Scene) -> list[str]:
    d = scene.dim
    out = []

    def need(key, value, length=d):
        if value is not None and len(value) != length:
            out.append(f"{key}: needs {length} entries for dim = {d} (got {value!r})")

    need("domain.min", scene.domain.min)
    need("domain.max", scene.domain.max)
    need("gravity", scene.gravity)
    for i, p in enumerate(scene.domain.periodic):
        need(f"domain.periodic.{i}.shift", p.shift)
    for i, s in enumerate(scene.solids):
        if s.type in ("box", "tank"):
            need(f"solids.{i}.min", s.min)
            need(f"solids.{i}.size", s.size)
        if s.type == "polygon":
            for j, v in enumerate(s.vertices):
                need(f"solids.{i}.vertices.{j}", v, 2)
    for i, s in enumerate(scene.solids):
        need(f"solids.{i}.velocity", s.velocity)
    for i, f in enumerate(scene.fluids):
        need(f"fluids.{i}.min", f.min)
        need(f"fluids.{i}.size", f.size)
        need(f"fluids.{i}.velocity", f.velocity)
    if scene.air is not None:
        for i, b in enumerate(scene.air.boxes):
            need(f"air.boxes.{i}.min", b.min)
            need(f"air.boxes.{i}.size", b.size)
    for name in ("inflow", "outflow"):
        reg = getattr(scene.boundaries, name)
        if reg is not None:
            need(f"boundaries.{name}.min", reg.min)
            need(f"boundaries.{name}.size", reg.size)
    for i, s in enumerate(scene.solids):
        if s.type == "steps":
            need(f"solids.{i}.origin", s.origin, 2)
    for i, p in enumerate(scene.probes):
        for key in ("points", "line", "grid"):
            for j, v in enumerate(getattr(p, key) or []):
                need(f"probes.{i}.{key}.{j}", v)
    return out


def _structure_problems(scene: Scene) -> list[str]:
    out = []
    d = scene.dim
    lo, hi = np.array(scene.domain.min), np.array(scene.domain.max)
    for a in range(d):
        if hi[a] <= lo[a]:
            out.append(f"domain.max: must exceed domain.min on axis {'xyz'[a]} (got {scene.domain.max!r})")
    names = [p.name for p in scene.phases]
    for i, name in enumerate(names):
        if names.index(name) != i:
            out.append(f"phases.{i}.name: duplicate phase name (got {name!r})")
    seen_axes = []
    shifted = 0
    for i, p in enumerate(scene.domain.periodic):
        a = "xyz".index(p.axis)
        if a >= d:
            out.append(f"domain.periodic.{i}.axis: no such axis in {d}D (got {p.axis!r})")
            continue
        if a in seen_axes:
            out.append(f"domain.periodic.{i}.axis: axis listed twice (got {p.axis!r})")
        seen_axes.append(a)
        if p.shift is not None and any(s != 0 for s in p.shift):
            shifted += 1
            if p.shift[a] != 0:
                out.append(f"domain.periodic.{i}.shift: the component along the periodic axis must be 0 "
                           f"(got {p.shift!r})")
    if shifted > 1:
        out.append("domain.periodic: at most one periodic axis may carry a shift")
    for i, p in enumerate(scene.domain.periodic):
        if p.shift is not None and any(s != 0 for s in p.shift):
            for b in range(d):
                if p.shift[b] != 0 and b in [("xyz".index(q.axis)) for q in scene.domain.periodic]:
                    if b != "xyz".index(p.axis):
                        out.append(f"domain.periodic.{i}.shift: a shift along another periodic axis is not "
                                   f"supported (got {p.shift!r})")
    sgs = scene.numerics.sgs
    if sgs.mixing_length is not None:
        if not sgs.enabled:
            out.append(f"numerics.sgs.mixing_length: the mixing length is part of the sub-grid viscosity; set "
                       f"numerics.sgs.enabled: true or leave mixing_length out (got {sgs.mixing_length!r})")
        if not scene.solids:
            out.append(f"numerics.sgs.mixing_length: the mixing length is measured from solid surfaces and the "
                       f"scene has no solids (got {sgs.mixing_length!r})")
    for i, name in enumerate(scene.numerics.guard.remove_escaped):
        if name not in names:
            out.append(f"numerics.guard.remove_escaped.{i}: no phase of that name; phases are {names} (got {name!r})")
    for i, p in enumerate(scene.phases):
        if p.density_band is not None and not p.density_band[0] < 1.0 < p.density_band[1]:
            out.append(f"phases.{i}.density_band: must satisfy low < 1 < high (got {p.density_band!r})")
    band = scene.numerics.guard.density_band
    if not band[0] < 1.0 < band[1]:
        out.append(f"numerics.guard.density_band: must satisfy low < 1 < high (got {band!r})")
    for i, f in enumerate(scene.fluids):
        if f.phase not in names:
            out.append(f"fluids.{i}.phase: no phase of that name; phases are {names} (got {f.phase!r})")
        if any(s <= 0 for s in f.size):
            out.append(f"fluids.{i}.size: every edge must be positive (got {f.size!r})")
    for i, f in enumerate(scene.fluids):
        if f.where is not None:
            import ast

            from ..scene.expr import ExpressionError, check, evaluate

            try:
                tree = check(f.where)
                if scene.dim == 2 and any(isinstance(n, ast.Name) and n.id == "z" for n in ast.walk(tree)):
                    raise ExpressionError("z is not a coordinate of a 2-D scene (use x and y)")
                evaluate(f.where, np.asarray([f.min], float))  # a number, not a condition, is found here
            except ExpressionError as exc:
                out.append(f"fluids.{i}.where: {exc} (got {f.where!r})")
    if scene.air is not None:
        air = scene.air
        if air.phase not in names:
            out.append(f"air.phase: no phase of that name; phases are {names} (got {air.phase!r})")
        if air.band_h is not None and air.band_m is not None:
            out.append(f"air.band_m: give band_h or band_m, not both (got band_h = {air.band_h!r}, "
                       f"band_m = {air.band_m!r})")
        if air.band_h is None and air.band_m is None and not air.boxes:
            out.append("air: seeds nothing: give band_h, band_m or boxes")
        banded = air.band_h is not None or air.band_m is not None
        if air.phase in names and all(f.phase == air.phase for f in scene.fluids) and (banded or not air.boxes):
            out.append(f"air.{'band_m' if air.band_m is not None else 'band_h'}: there is no non-air fluid block to "
                       f"put a band around (every fluid block is of air.phase {air.phase!r})")
        rho0 = {ph.name: ph.rho0 for ph in scene.phases}
        others = [r for name, r in rho0.items() if name != air.phase]
        if air.phase in rho0 and others and rho0[air.phase] > max(others):  # equal densities: a 1:1 test
            out.append(f"air.phase: {air.phase!r} is the densest phase (rho0 = {rho0[air.phase]:g} kg/m^3); the air "
                       f"seeded around the water is the light phase (got {air.phase!r})")
        for i, b in enumerate(air.boxes):
            if any(v <= 0 for v in b.size):
                out.append(f"air.boxes.{i}.size: every edge must be positive (got {b.size!r})")
        if air.refill_max_fill is not None and air.refill_every is None:
            out.append(f"air.refill_max_fill: says where the refill puts air; set air.refill_every or leave "
                       f"refill_max_fill out (got {air.refill_max_fill!r})")
        if air.refill_open and air.refill_max_fill is None:
            out.append(f"air.refill_open: its paths are the nodes filled less than air.refill_max_fill; set "
                       f"air.refill_max_fill (and air.refill_every) or leave refill_open out (got {air.refill_open!r})")
        if air.prune_every is not None:
            for i, p in enumerate(scene.domain.periodic):
                if p.shift is not None and any(v != 0 for v in p.shift):
                    out.append(f"air.prune_every: far air is not pruned across a shifted periodic axis "
                               f"(domain.periodic.{i}.shift = {p.shift!r}); leave prune_every out "
                               f"(got {air.prune_every!r})")
    out += _region_problems(scene, names)
    for i, s in enumerate(scene.solids):
        if s.type == "steps":
            if d != 2:
                out.append(f"solids.{i}.type: steps are 2D only (got 'steps' with dim = {d})")
            if (s.step_length is None) == (s.slope_deg is None):
                out.append(f"solids.{i}.step_length: give step_length or slope_deg, one of them "
                           f"(got step_length = {s.step_length!r}, slope_deg = {s.slope_deg!r})")
    for i, s in enumerate(scene.solids):
        if s.type in ("box", "tank") and any(v <= 0 for v in s.size):
            out.append(f"solids.{i}.size: every edge must be positive (got {s.size!r})")
        if s.type == "polygon" and d != 2:
            out.append(f"solids.{i}.type: polygons are 2D only (got 'polygon' with dim = {d})")
        if s.type == "tank":
            for side in s.open:
                if "xyz".index(side[0]) >= d:
                    out.append(f"solids.{i}.open: no side {side!r} in {d}D")
    out += _moving_wall_problems(scene)
    return out


def _moving_wall_problems(scene: Scene) -> list[str]:
    """A solid's velocity is a sliding surface: the particles stay put, so the solid may move only along
    axes on which the fluid meets none of its faces (those would have to move through the fluid)."""
    out = []
    lo, hi = scene.domain.min, scene.domain.max
    for i, s in enumerate(scene.solids):
        if s.velocity is None or len(s.velocity) != scene.dim:
            continue  # a wrong length is reported with the other vectors
        key = f"solids.{i}.velocity"
        moving = [a for a, u in enumerate(s.velocity) if u != 0.0]
        if not moving:
            continue
        if s.type not in ("box", "tank"):
            out.append(f"{key}: only box and tank solids may slide (their faces lie along the axes); a {s.type} "
                       f"has faces across its motion (got {s.velocity!r})")
            continue
        if s.condition != "no_slip":
            out.append(f"{key}: a {s.condition.replace('_', '-')} wall exerts no tangential stress, so sliding it "
                       f"changes nothing; set solids.{i}.condition: no_slip or leave velocity out "
                       f"(got {s.velocity!r})")
        for a in moving:
            axis = "xyz"[a]
            if s.type == "box":
                if s.min[a] > lo[a] or s.min[a] + s.size[a] < hi[a]:
                    out.append(f"{key}: a box that moves along {axis} must span the domain along {axis} "
                               f"([{lo[a]:g}, {hi[a]:g}] m), or the fluid meets a face that moves through it "
                               f"(got velocity {s.velocity!r}, box from {s.min[a]:g} to {s.min[a] + s.size[a]:g} m)")
            else:
                closed = [side for side in (axis + "-", axis + "+") if side not in s.open]
                if closed:
                    out.append(f"{key}: a tank that moves along {axis} must be open on both sides of {axis} "
                               f"(its walls {closed} would move through the fluid; got velocity {s.velocity!r})")
    return out


def _region_problems(scene: Scene, names: list[str]) -> list[str]:
    out = []
    b = scene.boundaries
    if (b.inflow or b.outflow) and scene.dim != 2:
        out.append("boundaries: inflow and outflow regions are 2D only (flow along +x, gravity along -y)")
    if b.inflow is not None:
        reg = b.inflow
        if any(v <= 0 for v in reg.size):
            out.append(f"boundaries.inflow.size: every edge must be positive (got {reg.size!r})")
        elif reg.depth > reg.size[1] + 1e-12:
            out.append(f"boundaries.inflow.depth: deeper than the region ({reg.size[1]:g} m) (got {reg.depth!r})")
        if reg.water_phase not in names:
            out.append(f"boundaries.inflow.water_phase: no phase of that name; phases are {names} "
                       f"(got {reg.water_phase!r})")
        if reg.air_phase is not None and reg.air_phase not in names:
            out.append(f"boundaries.inflow.air_phase: no phase of that name; phases are {names} "
                       f"(got {reg.air_phase!r})")
        if reg.profile:
            from ..scene.expr import ExpressionError, check_value, evaluate_value

            try:
                check_value(reg.profile, {"y", "d", "U"})
                y = np.linspace(0.0, reg.depth, 101)[1:]  # above the floor (a power law is 0 on it), to the surface
                u = evaluate_value(reg.profile, {"y": y, "d": reg.depth, "U": reg.velocity})
                bad = ~(np.isfinite(u) & (u > 0))
                if bad.any():
                    raise ExpressionError(f"u = {u[bad][0]:g} m/s at y = {y[bad][0]:g} m: the inflow must move "
                                          f"into the domain (u > 0) at every height up to the depth")
            except ExpressionError as exc:
                out.append(f"boundaries.inflow.profile: {exc} (got {reg.profile!r})")
    if b.outflow is not None and any(v <= 0 for v in b.outflow.size):
        out.append(f"boundaries.outflow.size: every edge must be positive (got {b.outflow.size!r})")
    if scene.dim == 2:  # the regions lie beside the main region, upstream and downstream of it along x
        x_lo, x_hi = float(scene.domain.min[0]), float(scene.domain.max[0])
        tol = 1e-9 * max(1.0, abs(x_lo), abs(x_hi))
        if b.inflow is not None and b.inflow.size[0] > 0 and b.inflow.min[0] + b.inflow.size[0] > x_lo + tol:
            out.append(f"boundaries.inflow.min: the region reaches into the main region (its +x face at x = "
                       f"{b.inflow.min[0] + b.inflow.size[0]:g} m, past domain.min x = {x_lo:g} m); it lies upstream "
                       f"of the domain, its +x face at or before domain.min (got min {list(b.inflow.min)!r}, size "
                       f"{list(b.inflow.size)!r})")
        if b.outflow is not None and b.outflow.min[0] < x_hi - tol \
                and b.outflow.min[0] + b.outflow.size[0] < x_hi - tol:
            out.append(f"boundaries.outflow.min: the region lies inside the main region (x = {b.outflow.min[0]:g} to "
                       f"{b.outflow.min[0] + b.outflow.size[0]:g} m, short of domain.max x = {x_hi:g} m), where "
                       f"every fluid particle past its start would leave the flow, the main region's downstream end "
                       f"included; it lies downstream of the domain, from domain.max on, or reaches the domain's end "
                       f"(got min {list(b.outflow.min)!r}, size {list(b.outflow.size)!r})")
    times = [st.t for st in b.stages]
    if b.stages:
        if times[0] != 0:
            out.append(f"boundaries.stages.0.t: the first stage starts at t = 0 (got {times[0]!r})")
        for i in range(1, len(times)):
            if times[i] <= times[i - 1]:
                out.append(f"boundaries.stages.{i}.t: stages must start in increasing time (got {times[i]!r})")
        for i, st in enumerate(b.stages):
            if st.mode == "periodic" and not scene.domain.periodic:
                out.append(f"boundaries.stages.{i}.mode: 'periodic' needs domain.periodic (got {st.mode!r})")
            if st.mode == "open" and b.inflow is None and b.outflow is None:
                out.append(f"boundaries.stages.{i}.mode: 'open' needs an inflow or outflow region (got {st.mode!r})")
    probe_names = [p.name for p in scene.probes]
    for i, p in enumerate(scene.probes):
        given = [k for k in ("points", "line", "grid") if getattr(p, k) is not None]
        if len(given) != 1:
            out.append(f"probes.{i}: give exactly one of points, line, grid (got {given or 'none'})")
        if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", p.name):
            out.append(f"probes.{i}.name: a file stem of letters, digits, '_', '-' and '.', starting with a letter "
                       f"or digit (got {p.name!r})")
        if probe_names.index(p.name) != i:
            out.append(f"probes.{i}.name: duplicate probe name (got {p.name!r})")
        if any(k < 1 for k in p.n):
            out.append(f"probes.{i}.n: counts must be at least 1 (got {p.n!r})")
        elif p.line is not None and len(p.n) != 1:
            out.append(f"probes.{i}.n: a line takes one count, its number of points (got {p.n!r})")
        elif p.grid is not None and len(p.n) not in (1, scene.dim):
            out.append(f"probes.{i}.n: a grid takes one count for every axis or one per axis, {scene.dim} here "
                       f"(got {p.n!r})")
        if p.average is not None and p.average[1] <= p.average[0]:
            out.append(f"probes.{i}.average: the window must end after it starts (got {p.average!r})")
        out += _probe_outside(scene, i, p)
    return out


def _probe_outside(scene: Scene, i: int, p) -> list[str]:
    """A probe that would sample nothing: a point outside the domain, a line or grid whose box misses it."""
    lo, hi = np.array(scene.domain.min, float), np.array(scene.domain.max, float)
    if len(lo) != scene.dim or len(hi) != scene.dim:
        return []  # said by the length checks
    span = f"the domain [{', '.join(f'{v:g}' for v in lo)}] to [{', '.join(f'{v:g}' for v in hi)}]"
    out = []
    for j, v in enumerate(p.points or []):
        if len(v) == scene.dim and (np.any(np.array(v) < lo) or np.any(np.array(v) > hi)):
            out.append(f"probes.{i}.points.{j}: outside {span} (got {list(v)!r})")
    for key in ("line", "grid"):
        ends = getattr(p, key)
        if ends is not None and all(len(v) == scene.dim for v in ends):
            a, b = np.array(ends[0], float), np.array(ends[1], float)
            if np.any(np.maximum(a, b) < lo) or np.any(np.minimum(a, b) > hi):
                out.append(f"probes.{i}.{key}: wholly outside {span} (got {[list(v) for v in ends]!r})")
    return out


BUILD_BYTES_PER_PARTICLE = 400  # the solver's ~210 B a particle (README, throughput) and the build's float64 arrays


def memory_problem(scene: Scene, params) -> str | None:
    """Why the fluid blocks alone need more memory than the machine has (a typo in dx that makes 10^8 particles),
    naming the count and the memory; None where they fit or the system does not say. Checked once the blocks are
    known to lie in the domain, before the checks whose cost grows as dx shrinks."""
    n = sum(math.prod(f.size) for f in scene.fluids) / params.dx ** params.dim
    try:
        memory = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # not a POSIX system that says
        return None
    if n * BUILD_BYTES_PER_PARTICLE <= memory:
        return None
    return (f"numerics.dx: {params.dx:g} m fills the fluid blocks with about {n:,.0f} particles, which need about "
            f"{n * BUILD_BYTES_PER_PARTICLE / 2**30:,.0f} GiB to build and run; this machine has "
            f"{memory / 2**30:,.1f} GiB (a larger dx)")


def _outline(v: np.ndarray) -> np.ndarray:
    """The closed polygon ``v`` without the vertices that make no corner: one repeated (also a first vertex
    repeated at the end) and one where the outline goes straight on. One where it turns straight back along itself
    stays (a spike of no width, whose edges meet: _crossing_edges finds them)."""
    v = np.asarray(v, float)
    changed = True
    while changed and len(v) > 3:
        changed = False
        for i in range(len(v)):
            a, b = v[i] - v[i - 1], v[(i + 1) % len(v)] - v[i]
            scale = float(np.linalg.norm(a) * np.linalg.norm(b))
            if scale == 0.0 or (abs(a[0] * b[1] - a[1] * b[0]) <= 1e-12 * scale and float(a @ b) > 0.0):
                v = np.delete(v, i, axis=0)
                changed = True
                break
    return v


def _crossing_edges(v: np.ndarray) -> tuple[int, int] | None:
    """The first two edges of the closed polygon ``v`` that are not neighbours and meet, or None (``v`` as
    _outline leaves it: a repeated vertex or a fold back along an edge would count as edges that meet)."""
    n = len(v)

    def side(p, q, r) -> float:
        return float((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]))

    for a in range(n):
        p1, p2 = v[a], v[(a + 1) % n]
        for b in range(a + 2, n):
            if a == 0 and b == n - 1:  # the last edge ends where the first starts
                continue
            q1, q2 = v[b], v[(b + 1) % n]
            d1, d2, d3, d4 = side(q1, q2, p1), side(q1, q2, p2), side(p1, p2, q1), side(p1, p2, q2)
            if d1 * d2 <= 0 and d3 * d4 <= 0 and not (d1 == d2 == d3 == d4 == 0 and (
                    max(p1[0], p2[0]) < min(q1[0], q2[0]) or max(q1[0], q2[0]) < min(p1[0], p2[0]) or
                    max(p1[1], p2[1]) < min(q1[1], q2[1]) or max(q1[1], q2[1]) < min(p1[1], p2[1]))):
                return a, b
    return None


def _stepped_period_problems(scene: Scene, i: int, s, tread: float) -> list[str]:
    """A stepped chute (falling towards +x) in a domain periodic along x: the period must be whole steps, start at
    a riser, lie on the steps, and re-enter as many steps higher as it holds."""
    out = []
    for k, per in enumerate(scene.domain.periodic):
        if per.axis != "x":
            continue
        x0, x1 = float(scene.domain.min[0]), float(scene.domain.max[0])
        n = (x1 - x0) / tread
        start = (x0 - float(s.origin[0])) / tread
        if abs(n - round(n)) > 1e-6 or round(n) < 1:
            out.append(f"domain: the period along x ({x1 - x0:g} m) is not a whole number of solids.{i}'s steps "
                       f"(l = {tread:g} m; {n:.4g} steps)")
            continue
        if abs(start - round(start)) > 1e-6:
            out.append(f"domain.min: the period must start at a riser of solids.{i} (origin x = {s.origin[0]:g} m, "
                       f"l = {tread:g} m; got x = {x0:g} m, {start:.4g} steps from the origin)")
        elif round(start) < 0 or round(start) + round(n) > s.count:
            out.append(f"solids.{i}.count: the period x = {x0:g} to {x1:g} m spans steps {round(start) + 1} to "
                       f"{round(start) + round(n)}, but the chute has {s.count} (got {s.count})")
        want = [0.0, round(n) * s.step_height]
        got = list(per.shift) if per.shift is not None else [0.0, 0.0]
        if any(abs(a - b) > 1e-9 * max(1.0, abs(b)) for a, b in zip(got, want)):
            out.append(f"domain.periodic.{k}.shift: a particle leaving the period of {round(n)} steps re-enters "
                       f"{round(n)} steps higher, shift [{want[0]:g}, {want[1]:g}] (got {per.shift!r})")
    return out


def _geometry_problems(scene: Scene) -> list[str]:
    from ..params import derive
    from ..scene.geometry import Box, Polygon, Tank, make_solid
    from .loader import ConfigError

    out = []
    try:
        params = derive(scene)
    except ConfigError as exc:
        return exc.problems
    d, dx = scene.dim, params.dx
    lo, hi = np.array(scene.domain.min, float), np.array(scene.domain.max, float)
    tol = 1e-9 * max(1.0, float(np.abs(hi - lo).max()))

    # features smaller than the particle spacing cannot be resolved
    for i, f in enumerate(scene.fluids):
        if min(f.size) < dx:
            out.append(f"fluids.{i}.size: an edge is smaller than numerics.dx = {dx:g} (got {f.size!r})")
    for key in ("inflow", "outflow"):
        reg = getattr(scene.boundaries, key)
        if reg is not None and min(reg.size) < dx:
            out.append(f"boundaries.{key}.size: an edge is smaller than numerics.dx = {dx:g} (got {reg.size!r})")
    solids = []
    for i, s in enumerate(scene.solids):
        solid = make_solid(s, params.wall_thickness, i)
        solids.append(solid)
        if isinstance(solid, (Box, Tank)) and min(s.size) < dx:
            out.append(f"solids.{i}.size: an edge is smaller than numerics.dx = {dx:g} (got {s.size!r})")
        if s.type == "steps" and scene.domain.periodic:
            from ..scene.geometry import step_length

            tread = "step_length" if s.step_length is not None else "slope_deg"  # the key the user gave
            for key, value in (("step_height", s.step_height), (tread, step_length(s))):
                if abs(value / dx - round(value / dx)) > 1e-6:
                    out.append(f"solids.{i}.{key}: a periodic stepped channel needs a whole number of dx "
                               f"(got {'l = ' if key == 'slope_deg' else ''}{value:g} m = {value / dx:.4g} dx)")
            out += _stepped_period_problems(scene, i, s, step_length(s))
        if s.type == "tank":
            for k, per in enumerate(scene.domain.periodic):
                walled = [f"{per.axis}{side}" for side in "-+" if f"{per.axis}{side}" not in s.open]
                if walled:
                    out.append(f"solids.{i}: the tank has walls across the periodic axis {per.axis} "
                               f"(domain.periodic.{k}; on {', '.join(walled)}): the flow would pass through them "
                               f"at the seam. Open those sides (solids.{i}.open: [{per.axis}-, {per.axis}+]) or "
                               f"drop the periodic axis")
        if isinstance(solid, Polygon):
            ext = solid.v.max(axis=0) - solid.v.min(axis=0)
            outline = _outline(solid.v)
            crossing = _crossing_edges(outline) if s.type == "polygon" else None  # a steps solid's never cross
            if crossing is not None:
                a, b = (int(np.flatnonzero(np.all(solid.v == outline[k], axis=1))[0]) for k in crossing)
                out.append(f"solids.{i}.vertices: the polygon's edges {a} and {b} cross (edge k runs from vertex k "
                           f"to the next): give the corners in order around the outline (got {s.vertices!r})")
            elif solid.area() <= 0:
                out.append(f"solids.{i}.vertices: the polygon has no area (got {s.vertices!r})")
            elif ext.min() < dx:
                out.append(f"solids.{i}.vertices: the polygon is thinner than numerics.dx = {dx:g}")

    inflow = scene.boundaries.inflow
    if inflow is not None:  # its floor on a solid: the water it injects runs along that floor
        x0, y0 = float(inflow.min[0]), float(inflow.min[1])
        xs = x0 + (np.arange(max(1, int(round(inflow.size[0] / dx)))) + 0.5) * dx

        def in_solid(y: float) -> np.ndarray:
            pts = np.stack([xs, np.full_like(xs, y)], axis=1)
            return np.any([sol.sdf(pts) < 0 for sol in solids], axis=0) if solids else np.zeros(len(xs), bool)

        below, above = in_solid(y0 - 0.5 * dx), in_solid(y0 + 0.5 * dx)
        if not below.all():
            out.append(f"boundaries.inflow.min: the region's floor y = {y0:g} m is not on a solid at "
                       f"x = {xs[int(np.argmin(below))]:.4g} m (no solid just below it); its floor must lie on a "
                       f"solid surface (got {inflow.min!r})")
        elif above.any():
            out.append(f"boundaries.inflow.min: the region reaches into a solid at x = {xs[int(np.argmax(above))]:.4g} "
                       f"m just above its floor y = {y0:g} m; its floor must lie on the solid's surface "
                       f"(got {inflow.min!r})")
    for i, p in enumerate(scene.probes):  # a point inside a solid has no fluid to sample, ever
        for j, v in enumerate(p.points or []):
            hits = [k for k, sol in enumerate(solids) if float(sol.sdf(np.asarray([v], float))[0]) < 0]
            if hits:
                out.append(f"probes.{i}.points.{j}: inside solids.{hits[0]}, where no fluid comes (got {list(v)!r})")
    for i, sp in enumerate(scene.solids):
        if sp.type == "tank" and len(set(sp.open)) < len(sp.open):
            out.append(f"solids.{i}.open: a side is listed twice (got {sp.open!r})")

    # fluid blocks inside the domain (and the boundary regions next to it)
    for reg in (scene.boundaries.inflow, scene.boundaries.outflow):
        if reg is not None:
            lo = np.minimum(lo, np.array(reg.min, float))
            hi = np.maximum(hi, np.array(reg.min, float) + np.array(reg.size, float))
    blocks = [(f"fluids.{i}", f) for i, f in enumerate(scene.fluids)]
    blocks += [(f"air.boxes.{i}", b) for i, b in enumerate(scene.air.boxes)] if scene.air is not None else []
    for key, f in blocks:
        flo = np.array(f.min, float)
        fhi = flo + np.array(f.size, float)
        if np.any(flo < lo - tol) or np.any(fhi > hi + tol):
            out.append(f"{key}: the block [{_fmt(flo)}, {_fmt(fhi)}] is not inside the domain "
                       f"[{_fmt(lo)}, {_fmt(hi)}]")
    g = np.array(scene.gravity, float)
    for i, sp in enumerate(scene.solids):  # past a tank's wall outside the domain the fluid leaves it
        if sp.type != "tank":
            continue
        tlo = np.array(sp.min, float)
        thi = tlo + np.array(sp.size, float)
        for a in range(scene.dim):
            for side, face, bound, key in (("-", tlo[a], lo[a], "min"), ("+", thi[a], hi[a], "size")):
                beyond = bound - face if side == "-" else face - bound
                up = (side == "+" and g[a] < 0) or (side == "-" and g[a] > 0)  # a lid: reached rising, if at all
                if f"{'xyz'[a]}{side}" not in sp.open and beyond > 0.5 * dx and not up:
                    out.append(f"solids.{i}.{key}: the tank's {'xyz'[a]}{side} wall at {'xyz'[a]} = {face:g} m lies "
                               f"outside the domain ({'xyz'[a]} from {lo[a]:g} to {hi[a]:g} m): the fluid would leave "
                               f"the domain before it reaches the wall; a tank inside the domain or a larger domain "
                               f"(got min {list(sp.min)!r}, size {list(sp.size)!r})")
    if out:
        return out
    too_big = memory_problem(scene, params)  # before the walk below, whose cost grows as dx shrinks
    if too_big is not None:
        return [too_big]

    # fluid that gravity would carry out of the domain without meeting a wall
    g = np.array(scene.gravity, float)
    periodic_axes = ["xyz".index(p.axis) for p in scene.domain.periodic]
    g_eff = g.copy()
    g_eff[periodic_axes] = 0.0
    gn = float(np.linalg.norm(g_eff))
    if gn > 0:
        down = g_eff / gn
        step = 0.5 * dx
        nmax = int(math.ceil(np.linalg.norm(hi - lo) / step)) + 2
        for i, f in enumerate(scene.fluids):
            flo = np.array(f.min, float)
            size = np.array(f.size, float)
            axes = [flo[a] + (np.arange(min(9, max(1, int(size[a] / dx)))) + 0.5) * size[a]
                    / min(9, max(1, int(size[a] / dx))) for a in range(d)]
            pts = np.stack([m.ravel() for m in np.meshgrid(*axes, indexing="ij")], axis=1)
            alive = np.ones(len(pts), bool)
            for _ in range(nmax):
                if not alive.any():
                    break
                pts = pts + step * down
                hit = np.zeros(len(pts), bool)
                for solid in solids:
                    hit |= solid.sdf(pts) < 0
                alive &= ~hit
                outside = np.any((pts < lo - 2 * params.h) | (pts > hi + 2 * params.h), axis=1)
                escaped = alive & outside
                if escaped.any():
                    k = int(np.argmax(escaped))
                    start = pts[k] - step * down * (_ + 1)
                    out.append(f"fluids.{i}: fluid near ({_fmt(start)}) would fall out of the domain along "
                               f"gravity {list(scene.gravity)}: no solid below it (add a wall or a tank)")
                    break
    return out


MOVIE_SUFFIXES = (".mp4", ".gif")
# point arrays a frame needs to be coloured by each render field
FIELD_ARRAYS = {"phase": ("phase",), "speed": ("velocity",), "pressure": ("pressure",), "density": ("density",),
                "vorticity": ("velocity",)}


def render_problems(r: Render, dim: int, arrays=None, label=lambda key: f"render.{key}") -> list[str]:
    """Problems of render settings; ``arrays`` (names of the frames' point arrays) when known,
    ``label`` turns a Render key into the name the user wrote (a dotted key or a flag)."""
    out = []
    movie = r.output
    if movie is not None:
        suffix = Path(movie).suffix.lower()
        if suffix not in MOVIE_SUFFIXES:
            out.append(f"{label('output')}: the movie must end in .mp4 or .gif (got {movie!r})")
    elif not r.stills:
        out.append(f"{label('output')}: no movie and no stills: nothing to render (got null with no stills)")
    w, h = r.size
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        out.append(f"{label('size')}: width and height must be 16 to 8192 pixels (got {w}x{h})")
    elif movie is not None and Path(movie).suffix.lower() == ".mp4" and (w % 2 or h % 2):
        out.append(f"{label('size')}: H.264 (.mp4) needs an even width and height (got {w}x{h})")
    if r.range is not None and not r.range[0] < r.range[1]:
        out.append(f"{label('range')}: low must be below high (got {r.range!r})")
    if r.view is not None:
        if any(len(corner) != dim for corner in r.view):
            out.append(f"{label('view')}: each corner needs {dim} entries for dim = {dim} (got {r.view!r})")
        elif not all(a < b for a, b in zip(*r.view)):
            out.append(f"{label('view')}: the lower corner must be below the upper one on every axis "
                       f"(got {r.view!r})")
    for t in r.stills:
        if t < 0:
            out.append(f"{label('stills')}: times must not be negative (got {t!r})")
    if r.cmap is not None:
        import matplotlib

        if r.cmap not in matplotlib.colormaps:
            out.append(f"{label('cmap')}: not a matplotlib colour map, e.g. viridis, plasma, coolwarm, RdBu_r "
                       f"(got {r.cmap!r})")
    if arrays is not None:
        missing = [a for a in FIELD_ARRAYS[r.field] if a not in arrays]
        if missing:
            out.append(f"{label('field')}: cannot colour by {r.field!r}: the frames have no {missing[0]!r} "
                       f"array; they have {', '.join(sorted(arrays))}")
    return out


def _fmt(a) -> str:
    return ", ".join(f"{v:g}" for v in a)


def validate_scene(scene: Scene, *, check_geometry: bool = True) -> list[str]:
    problems = _vec_problems(scene)
    if problems:
        return problems
    problems = _structure_problems(scene)
    if scene.render is not None:
        if not scene.output.frames:
            problems.append("render: rendering needs the frames; set output.frames: true (got output.frames false)")
        problems += render_problems(scene.render, scene.dim, set(scene.output.fields))
    if problems or not check_geometry:
        return problems
    return _geometry_problems(scene)

"""derive(scene) -> the frozen numbers a run uses: h, c0, Tait B and mass per phase,
C_mu, wall thickness, time-step limits. Computed once, printed by --check, saved in
params.json; the solver reads them and nothing else.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from .config.loader import ConfigError
from .config.schema import Scene
from .neighbors import pair_once_cells_unsupported
from .physics.integrators import viscous_step_factor
from .physics.kernels import get_kernel, viscosity_coefficient

ETA = 0.1  # the 0.01 h^2 regularisation of Eq. 9 is (ETA h)^2
LIGHT_FRACTION = 0.1  # a phase below this share of the densest's rest density is light (air), not a liquid


@dataclass(frozen=True)
class PhaseParams:
    name: str
    rho0: float
    mu: float
    gamma: float
    B: float
    mass: float
    nu: float
    density_band: tuple[float, float] = (0.5, 2.0)


@dataclass(frozen=True)
class Params:
    dim: int
    dx: float
    h: float
    support: float
    volume: float
    kernel: str
    kernel_alpha: float
    c_mu: float
    c0: float
    c0_source: str
    u_ref: float | None
    phases: tuple[PhaseParams, ...]
    gravity: tuple[float, ...]
    wall_layers: int
    wall_thickness: float
    continuity: str
    momentum: str
    sgs: bool
    sgs_cs: float
    sgs_mixing_length: float | None  # the cap of Prandtl's kappa d near solids [m]; None: Cs dx only
    sgs_kappa: float
    artificial_viscosity: float
    density_diffusion: float
    mass_modification: str
    background_pressure: float
    cfl: float
    cfl_force: float
    cfl_viscous: float
    dt_acoustic: float
    dt_force: float
    dt_viscous: float
    t_end: float
    output_interval: float
    precision: str
    domain_lo: tuple[float, ...]
    domain_hi: tuple[float, ...]
    periodic: dict = field(default_factory=dict)  # axis index -> shift vector
    density_band: tuple[float, float] = (0.5, 2.0)
    domain_margin: float = 0.0
    remove_escaped: tuple[int, ...] = ()
    stage: str = "closed"          # closed, open (inflow/outflow act) or periodic
    inflow: dict | None = None     # region box, depth, rows (see scene.regions)
    outflow: dict | None = None
    capacity: int | None = None
    shifting: float = 0.0          # coefficient A of Fickian particle shifting (0: off)
    wall_repulsion: float = 0.0    # reach of the short-range wall force in dx (0: off)
    wall_clearance: float = 0.0    # least distance from a solid surface in dx (0: off)
    wall_repulsion_scaling: str = "acceleration"  # or "pressure": D scaled by rho0_max / rho0_k
    link_cell_reach: int = 1       # link cells per support (1: 3^d cells walked, 2: 5^d)
    link_cell_skin: float = 0.3    # extra link cell width in h
    integrator: str = "midpoint"   # numerics.integrator: midpoint (two walks) or verlet (one walk)
    verlet_steps: int | None = None  # numerics.verlet_steps: an Euler step every this many (verlet; None: the first)
    verlet_filter: float = 0.05    # numerics.verlet_filter: the Robert-Asselin filter's nu (verlet)
    verlet_damping: str = "centred"  # numerics.verlet_damping: the damping from the walk at n or at n-1 (verlet)
    light_passes: str = "auto"     # runtime.light_passes: serial, parallel or auto (Solver decides)
    pair_walk: str = "auto"        # runtime.pair_walk: gather, once or auto (Solver decides)
    artificial_viscosity_walls: bool = True  # numerics.artificial_viscosity_walls: fluid-wall pairs in it
    wall_separation: str = "stretch"  # numerics.wall_separation, "free" (no parting wall pairs in tension) or
    # "isolated" (free only below the fluid share numerics.isolated_share)
    isolated_share: float = 0.5
    wall_tension: bool = False     # numerics.wall_tension: wall pairs' pressures not floored at p_b
    sliding_walls: tuple = ()      # (label, velocity) of each solid that slides (solids[].velocity)
    # the integrator's factor on cfl_viscous: the midpoint scheme's margin for a decaying viscous mode
    # (physics/integrators.py; 1 for midpoint)
    viscous_factor: float = 1.0
    air_refill: dict | None = None  # {"every": N steps, "phase": index, "lo": [...], "hi": [...]} or None
    air_prune: dict | None = None   # {"every": N steps, "phase": index, "beyond": distance in m} or None

    @property
    def dt_initial(self) -> float:
        return min(self.dt_acoustic, self.dt_force, self.dt_viscous)

    @property
    def dt_governing(self) -> str:
        limits = {"acoustic": self.dt_acoustic, "force": self.dt_force, "viscous": self.dt_viscous}
        return min(limits, key=limits.get)

    @property
    def moving_walls(self) -> bool:
        """Whether any solid slides: the wall particles then carry a velocity (compiled in only then)."""
        return bool(self.sliding_walls)

    def phase_index(self, name: str) -> int:
        return [p.name for p in self.phases].index(name)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["periodic"] = {"xyz"[a]: list(s) for a, s in self.periodic.items()}
        d["dt_initial"] = self.dt_initial
        d["dt_governing"] = self.dt_governing
        return d


def dt_limits(h: float, c0: float, vmax: float, amax: float, numax: float, cfl: float, cfl_force: float,
              cfl_viscous: float) -> dict[str, float]:
    """The three step limits of the adaptive scheme (physics.md section 6)."""
    return {
        "acoustic": cfl * h / (c0 + vmax),
        "force": cfl_force * math.sqrt(h / amax) if amax > 0 else math.inf,
        "viscous": cfl_viscous * h * h / numax if numax > 0 else math.inf,
    }


def fluid_height_along_gravity(scene: Scene) -> float:
    """Height along gravity of the fluid blocks of the liquids: the column whose fall sets the speed
    sqrt(2 |g| H). The blocks of light phases (below a tenth of the densest's rest density: air) are left out; air
    above or beside the water does not drive the flow, and counting it would raise c0 and shorten every step for
    nothing. Two liquids (oil over water) count both."""
    g = np.asarray(scene.gravity, float)
    gn = math.hypot(*g)  # no overflow of the squares for a huge (mistyped) gravity
    if gn == 0 or not scene.fluids:
        return 0.0
    up = -g / gn
    rho0 = {ph.name: ph.rho0 for ph in scene.phases}
    heavy = max(rho0.get(block.phase, 0.0) for block in scene.fluids)
    tops, bottoms = [], []
    for block in scene.fluids:
        if rho0.get(block.phase, 0.0) < LIGHT_FRACTION * heavy:
            continue
        lo = np.asarray(block.min, float)
        hi = lo + np.asarray(block.size, float)
        corners = np.array(np.meshgrid(*[[lo[a], hi[a]] for a in range(scene.dim)], indexing="ij"))
        corners = corners.reshape(scene.dim, -1).T
        s = corners @ up
        tops.append(s.max())
        bottoms.append(s.min())
    return float(max(tops) - min(bottoms))


def stages_of(scene: Scene) -> list[tuple[float, str]]:
    """(start time, mode) of every stage; a scene without stages has one."""
    b = scene.boundaries
    if b.stages:
        return [(st.t, st.mode) for st in b.stages]
    if b.inflow is not None or b.outflow is not None:
        return [(0.0, "open")]
    return [(0.0, "periodic" if scene.domain.periodic else "closed")]


def integrator_viscous_factor(num, numax: float) -> float:
    """The factor on numerics.cfl_viscous for numerics.integrator (physics/integrators.py): 1 for midpoint,
    s* / 2 for verlet, s* the largest sigma dt at which its leapfrog keeps a decaying viscous mode from growing.
    Refuses the centred leapfrog with too weak a filter in a viscous fluid: it lets that mode grow at any
    step."""
    if num.integrator != "verlet":
        return 1.0
    factor = viscous_step_factor("verlet", num.verlet_damping, num.verlet_filter, num.verlet_steps)
    if factor <= 0.0 and numax > 0.0:
        raise ConfigError([f"numerics.verlet_filter: {num.verlet_filter:g} with numerics.verlet_damping "
                           f"'centred' lets the leapfrog's odd-even mode of the viscous terms grow at any step "
                           f"length (nu = {numax:.3g} m^2/s; Euler steps every numerics.verlet_steps only reset "
                           f"it); set the filter higher (0.05 by default) or numerics.verlet_damping lagged "
                           f"(got {num.verlet_filter:g})"])
    return factor


def derive(scene: Scene, stage: str | None = None) -> Params:
    """The numbers of a run; ``stage`` (open, periodic, closed) defaults to the first stage."""
    stage = stage or stages_of(scene)[0][1]
    num = scene.numerics
    dim = scene.dim
    dx = num.dx
    h = num.h_over_dx * dx
    kernel = get_kernel(num.kernel)
    g = tuple(float(v) for v in scene.gravity)
    gmag = math.hypot(*g)

    u_ref = num.u_ref
    if num.c0 is not None:
        c0, source = float(num.c0), "numerics.c0"
    else:
        if u_ref is None:
            height = fluid_height_along_gravity(scene)
            if gmag == 0 or height == 0:
                raise ConfigError(["numerics.u_ref: needed to set the sound speed when gravity is zero "
                                   "(or give numerics.c0)"])
            u_ref = math.sqrt(2.0 * gmag * height)
            source = f"c0_factor * sqrt(2 |g| H), H = {height:.6g} m (the liquids' blocks)"
        else:
            source = "c0_factor * numerics.u_ref"
        c0 = num.c0_factor * u_ref
        if not math.isfinite(c0):
            raise ConfigError([f"numerics.c0: the sound speed {source} is not a finite number (got {c0}); check "
                               f"gravity (got {list(g)}) and the fluid blocks, or give numerics.u_ref or numerics.c0"])

    volume = dx**dim
    band = tuple(num.guard.density_band)
    phases = tuple(
        PhaseParams(p.name, p.rho0, p.mu, p.gamma, p.rho0 * c0 * c0 / p.gamma, p.rho0 * volume, p.mu / p.rho0,
                    tuple(p.density_band) if p.density_band else band)
        for p in scene.phases
    )
    layers = num.wall_layers if num.wall_layers is not None else int(math.ceil(2.0 * h / dx - 1e-9))
    numax = max(p.nu for p in phases)
    vmax0 = max((math.sqrt(sum(v * v for v in b.velocity)) for b in scene.fluids if b.velocity), default=0.0)
    viscous_factor = integrator_viscous_factor(num, numax)
    lim = dt_limits(h, c0, vmax0, gmag, numax, num.cfl, num.cfl_force, num.cfl_viscous * viscous_factor)
    periodic = {}
    for item in (scene.domain.periodic if stage != "open" else []):
        a = "xyz".index(item.axis)
        periodic[a] = tuple(float(s) for s in (item.shift or [0.0] * dim))
    interval = scene.output.interval if scene.output.interval is not None else num.t_end / 50.0
    lo, hi = list(map(float, scene.domain.min)), list(map(float, scene.domain.max))
    air_refill = None
    if scene.air is not None and scene.air.refill_every is not None:
        names = [p.name for p in scene.phases]
        # the main region only: the regions set their own particles
        air_refill = {"every": int(scene.air.refill_every), "phase": names.index(scene.air.phase),
                      "lo": list(lo), "hi": list(hi),
                      "max_fill": scene.air.refill_max_fill, "open": bool(scene.air.refill_open)}
    air_prune = None
    if scene.air is not None and scene.air.prune_every is not None:
        names = [p.name for p in scene.phases]
        air_prune = {"every": int(scene.air.prune_every), "phase": names.index(scene.air.phase),
                     "beyond": float(scene.air.prune_beyond_h) * h}
    inflow = outflow = None
    b = scene.boundaries
    if stage == "open" and b.inflow is not None:
        reg = b.inflow
        rlo = np.asarray(reg.min, float)
        rhi = rlo + np.asarray(reg.size, float)
        inflow = {"lo": rlo.tolist(), "hi": rhi.tolist(), "depth": reg.depth, "velocity": reg.velocity,
                  "profile": reg.profile, "water": [p.name for p in scene.phases].index(reg.water_phase),
                  "air": [p.name for p in scene.phases].index(reg.air_phase) if reg.air_phase else -1}
        lo = np.minimum(lo, rlo).tolist()
        hi = np.maximum(hi, rhi).tolist()
    if stage == "open" and b.outflow is not None:
        rlo = np.asarray(b.outflow.min, float)
        rhi = rlo + np.asarray(b.outflow.size, float)
        outflow = {"lo": rlo.tolist(), "hi": rhi.tolist(), "velocity": b.outflow.velocity}
        lo = np.minimum(lo, rlo).tolist()
        hi = np.maximum(hi, rhi).tolist()
    params = Params(
        dim=dim, dx=dx, h=h, support=2.0 * h, volume=volume, kernel=num.kernel,
        kernel_alpha=kernel.alpha(dim) / h**dim,
        c_mu=viscosity_coefficient(kernel, dim, ETA),
        c0=c0, c0_source=source, u_ref=u_ref, phases=phases, gravity=g,
        wall_layers=layers, wall_thickness=layers * dx,
        continuity=num.continuity, momentum=num.momentum, sgs=num.sgs.enabled, sgs_cs=num.sgs.cs,
        sgs_mixing_length=num.sgs.mixing_length, sgs_kappa=num.sgs.kappa,
        artificial_viscosity=num.artificial_viscosity,
        artificial_viscosity_walls=num.artificial_viscosity_walls,
        wall_separation=num.wall_separation,
        isolated_share=num.isolated_share, wall_tension=num.wall_tension,
        sliding_walls=tuple((sd.name or f"solids.{i} ({sd.type})", tuple(float(u) for u in sd.velocity))
                            for i, sd in enumerate(scene.solids)
                            if sd.velocity is not None and any(u != 0.0 for u in sd.velocity)),
        density_diffusion=num.density_diffusion,
        mass_modification=num.mass_modification, background_pressure=num.background_pressure,
        cfl=num.cfl, cfl_force=num.cfl_force, cfl_viscous=num.cfl_viscous, viscous_factor=viscous_factor,
        dt_acoustic=lim["acoustic"], dt_force=lim["force"], dt_viscous=lim["viscous"],
        t_end=num.t_end, output_interval=interval, precision=num.precision,
        domain_lo=tuple(lo), domain_hi=tuple(hi), periodic=periodic,
        stage=stage, inflow=inflow, outflow=outflow, capacity=num.capacity, wall_repulsion=num.wall_repulsion,
        shifting=num.shifting, wall_repulsion_scaling=num.wall_repulsion_scaling, wall_clearance=num.wall_clearance,
        air_refill=air_refill, air_prune=air_prune, link_cell_reach=num.link_cell_reach,
        link_cell_skin=num.link_cell_skin, integrator=num.integrator, verlet_steps=num.verlet_steps,
        verlet_filter=num.verlet_filter, verlet_damping=num.verlet_damping,
        light_passes=scene.runtime.light_passes, pair_walk=scene.runtime.pair_walk,
        density_band=band, domain_margin=num.guard.domain_margin_h * h,
        remove_escaped=tuple(sorted({[p.name for p in scene.phases].index(n) for n in num.guard.remove_escaped})),
    )
    if params.integrator == "verlet":
        why = verlet_unsupported(params)
        if why is not None:
            raise ConfigError([f"numerics.integrator: 'verlet' cannot run this scene: {why}; use 'midpoint' "
                               f"(got 'verlet')"])
    if params.wall_tension and params.wall_clearance <= 0.0:
        raise ConfigError(["numerics.wall_tension: true needs numerics.wall_clearance above 0 (got 0): a wall that "
                           "pulls on fluid in tension draws particles into its layers, and without the clearance "
                           "some went through them in the dam break and the stepped channel (docs/validation.md, "
                           "section stepped_channel_wall_tension); 0.25 kept them out"])
    if params.pair_walk == "once":
        why = pair_once_unsupported(params)
        if why is not None:
            raise ConfigError([f"runtime.pair_walk: the pair-once walk cannot run this scene: {why}; "
                               f"use 'gather' or 'auto' (got 'once')"])
    return params


def pair_once_unsupported(p: Params) -> str | None:
    """Why the pair-once momentum walk (runtime.pair_walk) cannot run these parameters, or None.
    The walk needs 2D cells with a non-periodic row axis (of reach 1 or 2); it carries every
    sum of the momentum walk (the acceleration, the wall fraction of remove_escaped, the wall
    clearance and particle shifting)."""
    return pair_once_cells_unsupported(p.dim, [a in p.periodic for a in range(p.dim)], p.link_cell_reach)


def verlet_unsupported(p: Params) -> str | None:
    """Why numerics.integrator verlet (both rates from one pair-once walk) cannot run these parameters, or
    None. The fused walk carries Eq. 6 with the mass modification, and the momentum walk's terms other than
    particle shifting and the wall clearance (whose moves the Taylor step of the positions does not take); the
    sub-grid viscosity needs its velocity gradient before the momentum sum, the wall separation rules the fluid
    share of the step before, and the inflow and outflow regions move their particles as prescribed. The
    density diffusion runs only with the damping of the walk before: the leapfrog lets a diffusion term at n
    grow."""
    if p.pair_walk == "gather":
        return "it needs the pair-once walk (runtime.pair_walk is 'gather')"
    why = pair_once_unsupported(p)
    if why is not None:
        return f"it needs the pair-once walk, and {why}"
    if p.continuity != "eq6":
        return f"its walk carries Eq. 6 only (numerics.continuity is '{p.continuity}')"
    if p.density_diffusion > 0.0 and p.verlet_damping != "lagged":
        return ("numerics.density_diffusion is not supported with it unless numerics.verlet_damping is 'lagged': "
                "the leapfrog of a diffusion term taken at n grows at any step (the dam break with delta = 0.1 "
                "failed at its 52nd step; docs/benchmarks.md, section verlet)")
    for on, name in ((p.sgs, "numerics.sgs.enabled"), (p.wall_separation != "stretch", "numerics.wall_separation"),
                     (p.inflow is not None or p.outflow is not None, "boundaries.inflow / outflow"),
                     (p.shifting > 0.0, "numerics.shifting"), (p.wall_clearance > 0.0, "numerics.wall_clearance"),
                     (p.wall_tension, "numerics.wall_tension")):
        if on:
            return f"{name} is not supported with it"
    return None

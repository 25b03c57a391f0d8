"""The solver: Taichi kernels for one time step and the step schedule.

One step is a kick-drift-kick (velocity Verlet) in which density is a position-like
variable driven by the velocity:

    kick/drift  v_h = v^n + dt/2 a^n,  x^{n+1} = x^n + dt v_h
    bin         link cells at x^{n+1}, particles reordered by cell
    midpoints   x^{n+1/2} = x^{n+1} - dt/2 v_h, once per particle
    outlet      (boundaries.outflow.velocity extrapolate) v and rho of the outflow particles near
                the outlet plane from their mirror images (after the midpoints, which take the
                velocity they moved with)
    continuity  drho = D(x^{n+1/2}, v_h) (Eq. 6), the pairs taken at the midpoint positions;
                the sub-grid viscosity from grad v_h in the same walk
    walls       rho^{n+1} = rho^n + dt drho, fluid pressure from the EOS; wall pressure and
                no-slip velocity extrapolated (Adami et al. 2012)
    momentum    a^{n+1} = A(x^{n+1}, rho^{n+1}, v_h) (Eq. 8, 9)
    kick        v^{n+1} = v_h + dt/2 a^{n+1};  guard and step limits
    shift       (numerics.shifting only) x^{n+1} moved down the particle concentration gradient
                found in the momentum walk

For the acoustic part (rho driven by v, v by rho) this is Stormer-Verlet: second order,
symplectic, stable up to k dt < 2. The viscous terms see v_h, which makes them a forward
Euler step (first order, stable for lambda dt < 2); predicting v^{n+1} for them instead
would be second order but unstable beyond lambda dt ~ 1.2, which the usual viscous limit
dt <= 0.125 h^2/nu exceeds. (A single fused walk that takes the midpoint velocity
and density from the previous step's derivatives is not: it amplifies acoustic modes,
which is why continuity and momentum are two walks.) The cells walked around a particle span
2h + skin on each side (numerics.link_cell_reach, link_cell_skin) so that the lists built at
x^{n+1} also hold every midpoint pair; dt keeps dt |v|max below half the skin.

Each loop at the top of the step kernel is one task. The three walks (continuity, walls,
momentum) always run in parallel; the light passes (kick/drift and binning, prefix sum, scatter,
reorder, equation of state, closing kick) run serially on the calling thread on the CPU while
that is cheaper than a thread-pool dispatch per task (runtime.light_passes).

The momentum walk either gathers (every particle sums over the cells around its own, so each
pair is evaluated from both ends) or, with runtime.pair_walk once (the CPU default where the
scene allows it), finds each pair once and gives both ends their part: the cells are taken in
strips, every (reach + 1)-th strip in one parallel pass (reach + 1 passes, up to 2 reach + 1 on a
periodic strip axis), so that no two threads write the same particle and no atomics are needed.
A particle's sums (the acceleration; grad C and div r of particle shifting; the wall fraction of
remove_escaped) come partly from its own pairs
and partly from those where it is the far end, added into its fields; the wall clearance's nearest
surface point is a least distance, with ties broken by the normal, so it too does not depend on
the order. The sums are the same up to the order of addition. The continuity walk goes each pair
once too (Eq. 6 with the mass modification, the density diffusion and the velocity gradient of the
sub-grid viscosity): over the midpoint positions it takes about 0.6 of the gathering walk.

Structure is compile-time (dimension, kernel, formulation, phase count, SGS, periodic axes);
numbers (h, c0, gravity, the phase table, dt) are run-time fields, so a new dx or c0 does
not recompile anything.
"""

import math
import warnings

import numpy as np
import taichi as ti

from .neighbors import GridSpec, LinkCells, make_grid_spec
from .params import ETA, Params, derive, dt_limits, pair_once_unsupported, stages_of, verlet_unsupported
from .physics import terms
from .physics.eos import make_eos
from .physics.kernels import get_kernel
from .scene.build import ParticleSet
from .state import FLUID, INFLOW, NO_SLIP, OUTFLOW, REMOVED, WALL, ParticleState, capacity_bucket

MIN_SKIN = 0.05  # [h] the thinnest skin a short periodic axis may shrink the link cells to

BIG = 1e30
NONE = 2147483647
INDEX_SPLIT = 4096  # a particle index returned through f32 as index // 4096 and index % 4096, each exact


@ti.func
def split_index(i):
    """A particle index (up to NONE) as two f32 that hold it exactly: one f32 rounds an index above 2^24."""
    return ti.Vector([ti.cast(i // INDEX_SPLIT, ti.f32), ti.cast(i % INDEX_SPLIT, ti.f32)])


def join_index(hi, lo) -> int:
    """The index split_index returned in two parts."""
    return int(hi) * INDEX_SPLIT + int(lo)


REMOVAL_REASONS = ("wall", "domain", "density", "speed", "far")  # why a light particle was deleted
WHY_WALL, WHY_DOMAIN, WHY_DENSITY, WHY_SPEED, WHY_FAR = range(len(REMOVAL_REASONS))
WALL_FRACTION_ESCAPED = 0.75  # sum of V W over wall neighbours: ~0.5 at a wall surface, ~1 inside


class CapacityExceeded(RuntimeError):
    """More particles were needed than the fields hold; nothing was overwritten."""


class Unstable(RuntimeError):
    """The guard found a bad particle; ``info`` says which, where and why."""

    def __init__(self, message: str, info: dict):
        super().__init__(message)
        self.info = info


# Break-even of the light passes (binning, reorder, equation of state, kicks), measured on the
# default dam break with 2 threads (docs/benchmarks.md, "Light passes"): serial, they cost about
# 26 ns per particle; in parallel, that work is shared among the threads, but each of the step's ~20
# light tasks pays a thread-pool dispatch of 0.05-0.1 ms, about 1.4 ms in all. Serial wins while the
# work the other threads would take off is below that: capacity x (1 - 1/threads) x 26 ns < 1.4 ms.
SERIAL_LIGHT_WORK = 55_000


def _on_cpu() -> bool:
    return str(ti.lang.impl.current_cfg().arch).split(".")[-1] in ("x64", "arm64")


def serial_light_passes(mode: str, capacity: int) -> bool:
    """Whether the light per-particle passes run serially (``runtime.light_passes``)."""
    cfg = ti.lang.impl.current_cfg()
    on_cpu = _on_cpu()
    if mode != "auto":
        if mode == "serial" and not on_cpu:
            warnings.warn("runtime.light_passes = 'serial' on a GPU runs each light pass on one GPU thread "
                          "(slow); 'auto' keeps them parallel there", RuntimeWarning, stacklevel=2)
        return mode == "serial"
    if not on_cpu:
        return False  # a serial loop on a GPU is one GPU thread
    threads = max(int(cfg.cpu_max_num_threads), 1)
    return threads == 1 or capacity * (1.0 - 1.0 / threads) <= SERIAL_LIGHT_WORK


def pair_once_walks(mode: str, params: Params) -> bool:
    """Whether the momentum walk evaluates each pair once (``runtime.pair_walk``)."""
    if mode == "gather":
        return False
    why = pair_once_unsupported(params)
    on_cpu = _on_cpu()
    if mode == "once":
        if why is not None:  # derive() refuses this already; a Params built by hand gets here
            raise ValueError(f"runtime.pair_walk = 'once': {why}")
        if not on_cpu:
            warnings.warn("runtime.pair_walk = 'once' on a GPU gives each strip of link cells to one GPU thread "
                          "(slow); 'auto' gathers there", RuntimeWarning, stacklevel=2)
        return True
    return on_cpu and why is None


def capacity_needed(params: Params, n: int) -> int:
    """The particle capacity a scene of ``n`` particles needs before numerics.capacity or the bucket rounding:
    ``n``, or with an inflow room to fill the whole domain, or with the air refill every free node of its region
    (a full lattice of the box, and a tenth more)."""
    def room(lo, hi) -> int:
        return int(1.1 * np.prod(np.array(hi) - np.array(lo)) / params.volume) + n

    need = n
    if params.inflow is not None:
        need = max(need, room(params.domain_lo, params.domain_hi))
    if params.air_refill is not None and len(params.phases) > 1:
        need = max(need, room(params.air_refill["lo"], params.air_refill["hi"]))
    return need


def grid_spec_of(params: Params, particles: ParticleSet) -> GridSpec:
    """The link cells of a scene: at least the support and the skin wide, over the domain and every particle. A
    period too short for 2 reach + 1 cells of the preferred width gets narrower cells and a thinner skin (so
    shorter steps), down to MIN_SKIN h; ValueError where even those do not fit."""
    n = len(particles)
    lo = np.minimum(particles.x.min(axis=0), params.domain_lo) if n else np.array(params.domain_lo)
    hi = np.maximum(particles.x.max(axis=0), params.domain_hi) if n else np.array(params.domain_hi)
    floor = params.support + min(MIN_SKIN, params.link_cell_skin) * params.h
    return make_grid_spec(params.dim, params.support + params.link_cell_skin * params.h, lo, hi, params.periodic,
                          params.domain_lo, params.domain_hi, params.link_cell_reach, floor)


def set_up_problems(params: Params, particles: ParticleSet) -> list[str]:
    """What stops a scene before its first step, found without Taichi (so that --check reports it, and a run
    refuses it with exit 2 before it clears its folder): a numerics.capacity below the particle count, a periodic
    axis too short for the link cells."""
    problems = []
    n = len(particles)
    if params.capacity is not None and params.capacity < n:
        need = capacity_needed(params, n)
        room = f", {need:,} with room for its inflow or air refill" if need > n else ""
        problems.append(f"numerics.capacity: {params.capacity} is below the {n:,} particles of the scene; null sizes "
                        f"it for the scene{room}")
    problems += _grid_problems(params, particles)
    return problems


def _grid_problems(params: Params, particles: ParticleSet, stage: str = "") -> list[str]:
    try:
        grid_spec_of(params, particles)
    except ValueError as exc:
        return [f"domain.periodic: {stage}{exc}, for a support 2h = {params.support:g} m (numerics.dx "
                f"{params.dx:g} m, h_over_dx {params.h / params.dx:g}); a longer period or a smaller dx"]
    return []


def later_stage_problems(scene, particles: ParticleSet) -> list[str]:
    """What would stop a run at the switch to a later stage (boundaries.stages), found before its first step: the
    stage's numbers refused (derive) or a periodic axis too short for its link cells. ``particles`` is the first
    stage's set (the later one's is part of it)."""
    from .config.loader import ConfigError

    problems = []
    for k, (t, mode) in enumerate(stages_of(scene)[1:], start=1):
        stage = f"the {mode} stage from t = {t:g} s (boundaries.stages.{k})"
        try:
            params = derive(scene, mode)
        except ConfigError as exc:
            problems += [f"{q}; in {stage}" for q in exc.problems]
            continue
        problems += _grid_problems(params, particles, f"in {stage}, ")
    return problems


def real_type(precision: str):
    return ti.f32 if precision == "f32" else ti.f64


@ti.data_oriented
class Solver:
    def __init__(self, params: Params, particles: ParticleSet, capacity: int | None = None):
        self.params = params
        self.dim = dim = params.dim
        self.real = real = real_type(params.precision)
        self.n_phases = len(params.phases)
        n = len(particles)
        self.refill = params.air_refill is not None and len(params.phases) > 1
        self.capacity = capacity or params.capacity or capacity_bucket(capacity_needed(params, n))
        if self.capacity < n:
            raise CapacityExceeded(f"numerics.capacity = {self.capacity} is below the {n} particles of the scene")
        # ---- compile-time structure
        self.kernel = get_kernel(params.kernel)
        self.continuity = params.continuity
        self.pressure_term = terms.PRESSURE_TERMS[params.momentum]
        self.sgs = params.sgs
        self.av = params.artificial_viscosity > 0.0
        self.av_walls = params.artificial_viscosity_walls  # fluid-wall pairs too (compile-time)
        self.wall_tension = params.wall_tension  # numerics.wall_tension: wall pairs' pressures unfloored
        self.moving_walls = params.moving_walls  # solids[].velocity: wall particles carry a sliding velocity
        any_wall = bool(np.any(particles.kind == WALL))
        # numerics.wall_separation: free (every fluid particle) or isolated (only those whose fluid share of
        # the kernel support, from the momentum walk of the step before, is below numerics.isolated_share)
        self.wall_free = params.wall_separation in ("free", "isolated") and any_wall
        self.wall_isolated = params.wall_separation == "isolated" and any_wall
        self.mass_mod = params.mass_modification if self.n_phases > 1 else "none"
        self.remove_escaped = tuple(params.remove_escaped)
        # deleted light particles per phase and reason (REMOVAL_REASONS): driven into a wall layer,
        # out of the domain, out of the density band, faster than c0 (or non-finite)
        self.removed_why = ti.field(ti.i32, shape=(self.n_phases, len(REMOVAL_REASONS)))
        self.added = 0  # air particles put on free nodes (air.refill_every)
        if self.refill:
            R = params.air_refill
            self.node_shape = tuple(max(int(round((R["hi"][a] - R["lo"][a]) / params.dx)), 1) for a in range(dim))
            self.node_lo = tuple(float(v) for v in R["lo"])
            self.refill_phase = int(R["phase"])
            self.refill_fill = R["max_fill"] is not None  # False: the 0.9 dx test alone
            self.refill_max_fill = float(R["max_fill"] or 0.0)
            self.refill_open = bool(R["open"])  # air.refill_open: nodes connected to open space
            if self.refill_open:  # per node: 0 blocked, 1 a path, 2 open (reached from open space)
                self.node_state = ti.field(ti.i32, shape=self.node_shape)
        self.prune = params.air_prune is not None and len(params.phases) > 1
        if self.prune:  # far air deleted (air.prune_every): cells that hold water, and the reach in cells
            if any(any(v != 0.0 for v in params.periodic[a]) for a in params.periodic):
                raise ValueError("air.prune_every does not work with a shifted periodic axis (the cell distance "
                                 "to the water ignores the shift); leave it out of this scene")
            self.prune_phase = int(params.air_prune["phase"])
        # boundary regions (open stage): compile-time presence, run-time numbers
        self.has_inflow = params.inflow is not None
        self.has_outflow = params.outflow is not None
        self.inflow_count = ti.field(ti.i32, shape=self.n_phases)   # particles that entered the main region
        # particles that entered the outflow region, less those a backflow carried back out of it (net: below zero
        # where the region's fluid of the start goes upstream)
        self.outflow_count = ti.field(ti.i32, shape=self.n_phases)
        self.next_id = ti.field(ti.i32, shape=())
        rows = particles.inflow_rows if self.has_inflow else None
        self.n_rows = len(rows["y"]) if rows is not None else 1
        self.row_y = ti.field(real, shape=self.n_rows)
        self.row_u = ti.field(real, shape=self.n_rows)
        self.row_rho = ti.field(real, shape=self.n_rows)
        self.row_phase = ti.field(ti.i32, shape=self.n_rows)
        self.row_cursor = ti.field(real, shape=self.n_rows)
        self.out_extrapolate = self.has_outflow and params.outflow["velocity"] == "extrapolate"
        self.dd = params.density_diffusion > 0.0
        self.gamma7 = all(p.gamma == 7.0 for p in params.phases)
        self.eos_p, self.eos_rho = make_eos(self.gamma7)
        self.has_walls = bool(np.any(particles.kind == WALL))
        self.wall_rep = params.wall_repulsion > 0.0 and self.has_walls
        self.clear = params.wall_clearance > 0.0 and self.has_walls
        self.shift = params.shifting > 0.0
        # numerics.integrator verlet: both rates from one pair-once walk (the two-step leapfrog)
        self.verlet = params.integrator == "verlet"
        # numerics.verlet_damping lagged: the walk sums the damping terms apart, and the leapfrog advances with
        # the pressure and continuity rates of this walk and the damping rates of the walk before
        self.lag = self.verlet and params.verlet_damping == "lagged"
        self.lag_dd = self.lag and self.dd
        self.contacts = ti.field(ti.i32, shape=self.n_phases)  # moves back to the wall clearance
        self.periodic_axes = tuple(sorted(params.periodic))
        periodic = tuple(a in params.periodic for a in range(dim))
        shifted = any(any(s != 0.0 for s in params.periodic[a]) for a in params.periodic)

        self.serial_light = serial_light_passes(params.light_passes, self.capacity)
        self.state = ParticleState(dim, self.capacity, real, self.n_phases, sgs=self.sgs, clearance=self.clear,
                                   shifting=self.shift, fluid_share=self.wall_isolated, verlet=self.verlet,
                                   lagged=self.lag, lagged_drho=self.lag_dd,
                                   pressure=self.wall_free or self.out_extrapolate)
        self.cell_min = params.support + params.link_cell_skin * params.h
        reach = params.link_cell_reach
        self.grid_spec = grid_spec_of(params, particles)
        self.skin = reach * min(self.grid_spec.cell_size) - params.support
        self.cells = LinkCells(dim, self.capacity, capacity_bucket(self.grid_spec.total + 1), real, periodic,
                               shifted, reach, serial=self.serial_light)
        self.cells.set_grid(self.grid_spec)
        self.pair_once = pair_once_walks(params.pair_walk, params)
        # the continuity walk each pair once too where its terms are those the pair-once form carries
        # (Eq. 6, with the mass modification, density diffusion and the sub-grid viscosity's velocity
        # gradient, whose far ends' parts need a tensor field)
        self.continuity_once = self.pair_once and self.continuity == "eq6"
        if self.verlet:
            why = verlet_unsupported(params)
            if why is None and not self.continuity_once:
                why = "it needs the pair-once walk, which runtime.pair_walk 'auto' leaves off on a GPU"
            if why is not None:  # derive() refuses most of these already; a Params built by hand gets here
                raise ValueError(f"numerics.integrator = 'verlet': {why}")
        self.grad_v = (ti.Matrix.field(self.dim, self.dim, real, shape=self.capacity)
                       if (self.continuity_once and self.sgs) else None)
        # numerics.sgs.mixing_length: the sub-grid length grows as kappa d away from the solids, d from a
        # raster of the distance to their surfaces made at set-up (scene.build.attach_geometry)
        self.mixing = self.sgs and params.sgs_mixing_length is not None
        self.wall_dist = None
        if self.mixing:
            raster = particles.wall_distance
            if raster is None:
                raise ValueError("numerics.sgs.mixing_length needs the particle set's wall distance raster "
                                 "(scene.build.attach_geometry makes it)")
            self.wall_dist = ti.field(real, shape=raster.values.shape)
            self.wall_dist.from_numpy(np.asarray(raster.values, dtype=np.float64 if real == ti.f64 else np.float32))
            self.wall_dist_raster = raster
        self.escape_test = len(self.remove_escaped) > 0 and self.has_walls
        # the pair-once walk writes the wall fraction of remove_escaped and the div r of particle shifting
        # from both ends of a pair, so they are fields (the other sums have fields already)
        self.wall_frac = ti.field(real, shape=self.capacity) if (self.pair_once and self.escape_test) else None
        self.div_r = ti.field(real, shape=self.capacity) if (self.pair_once and self.shift) else None
        self.cells.register(self.state.reorder_pairs())
        if self.prune:
            self.wet = ti.field(ti.u8, shape=self.cells.cell_capacity)
            self.prune_cells = int(math.ceil(params.air_prune["beyond"] / min(self.grid_spec.cell_size)))

        vec = ti.types.vector(dim, real)
        self.prm = ti.Struct.field(
            {"h": real, "inv_h": real, "alpha": real, "support2": real, "volume": real,
             "c_mu": real, "eta2h2": real, "cs_dx2": real, "gravity": vec, "lo": vec, "hi": vec,
             "p_b": real, "dt": real, "skin": real, "c0": real,
             "alpha_c0_h": real, "delta_c0_h": real, "inv_c02": real, "dx": real,
             "in_x0": real, "in_x1": real, "out_x0": real, "out_x1": real, "rep2": real, "clear": real,
             "shift_Ah": real, "shift_u": real, "isolated_share": real, "dt_prev": real, "euler": real, "ra_nu": real,
             "ml_max": real, "kappa": real, "wd_origin": vec, "wd_inv": real},
            shape=())
        self.ph = ti.Struct.field(
            {"rho0": real, "mass": real, "B": real, "gamma": real, "inv_gamma": real, "mu": real,
             "band_lo": real, "band_hi": real, "rep_D": real},
            shape=self.n_phases)
        self._set_params()
        self.state.load(particles.arrays())
        self.next_id[None] = int(particles.id.max()) + 1 if n else 0
        if rows is not None:
            self.row_y.from_numpy(np.asarray(rows["y"], dtype=self.state_dtype()))
            self.row_u.from_numpy(np.asarray(rows["u"], dtype=self.state_dtype()))
            self.row_rho.from_numpy(np.asarray(rows["rho"], dtype=self.state_dtype()))
            self.row_phase.from_numpy(np.asarray(rows["phase"], dtype=np.int32))
            self.row_cursor.from_numpy(np.asarray(rows["cursor"], dtype=self.state_dtype()))
        self.t = 0.0
        self.steps = 0
        self.last_stats: dict | None = None

    # ------------------------------------------------------------------ set-up
    def _set_params(self):
        P = self.params
        m = self.prm[None]
        m.h = P.h
        m.inv_h = 1.0 / P.h
        m.alpha = P.kernel_alpha
        m.support2 = P.support**2
        m.volume = P.volume
        m.c_mu = P.c_mu
        m.eta2h2 = (ETA * P.h) ** 2
        m.cs_dx2 = (P.sgs_cs * P.dx) ** 2
        if self.mixing:
            m.ml_max = P.sgs_mixing_length
            m.kappa = P.sgs_kappa
            m.wd_origin = list(self.wall_dist_raster.origin)
            m.wd_inv = 1.0 / self.wall_dist_raster.spacing
        m.gravity = list(P.gravity)
        lo = np.array(P.domain_lo, float) - P.domain_margin
        hi = np.array(P.domain_hi, float) + P.domain_margin
        for a in P.periodic:
            lo[a], hi[a] = -BIG, BIG
        m.lo = lo.tolist()
        m.hi = hi.tolist()
        m.p_b = P.background_pressure
        m.dt = 0.0
        m.skin = self.skin
        m.c0 = P.c0
        m.alpha_c0_h = P.artificial_viscosity * P.c0 * P.h
        m.delta_c0_h = P.density_diffusion * P.c0 * P.h
        m.inv_c02 = 1.0 / P.c0**2
        m.dx = P.dx
        m.rep2 = (P.wall_repulsion * P.dx) ** 2
        m.clear = P.wall_clearance * P.dx
        m.shift_Ah = P.shifting * P.h
        m.isolated_share = P.isolated_share
        m.ra_nu = P.verlet_filter
        if P.inflow is not None:
            m.in_x0, m.in_x1 = P.inflow["lo"][0], P.inflow["hi"][0]
        if P.outflow is not None:
            m.out_x0, m.out_x1 = P.outflow["lo"][0], P.outflow["hi"][0]
        self.prm[None] = m
        for k, ph in enumerate(P.phases):
            e = self.ph[k]
            e.rho0, e.mass, e.B, e.gamma, e.inv_gamma, e.mu = ph.rho0, ph.mass, ph.B, ph.gamma, 1.0 / ph.gamma, ph.mu
            e.band_lo, e.band_hi = ph.density_band
            # the wall force's D: one acceleration scale for all phases, or one pressure scale
            scale = 1.0
            if P.wall_repulsion_scaling == "pressure":
                scale = max(q.rho0 for q in P.phases) / ph.rho0
            e.rep_D = (0.1 * P.c0) ** 2 * scale
            self.ph[k] = e

    def state_dtype(self):
        return np.float32 if self.real == ti.f32 else np.float64

    # ------------------------------------------------------------------ helpers
    @ti.func
    def wrap(self, x):
        """Periodic re-entry: leaving the max face moves a particle by -L e_a + s."""
        y = x
        g = self.cells.grid[None]
        for a in ti.static(self.periodic_axes):
            if y[a] >= g.origin[a] + g.period[a]:
                for b in ti.static(range(self.dim)):
                    y[b] += g.shift[a, b]
                y[a] -= g.period[a]
            elif y[a] < g.origin[a]:
                for b in ti.static(range(self.dim)):
                    y[b] -= g.shift[a, b]
                y[a] += g.period[a]
        return y

    @ti.func
    def grad_w(self, acc: ti.template(), r, r2):
        """grad_a W_ab for r = x_a - x_b inside the support (r2 > 0)."""
        rl = ti.sqrt(r2)
        return r * (acc.alpha_g * self.kernel.df(rl * acc.inv_h) / rl)

    @ti.func
    def w(self, acc: ti.template(), r2):
        """W_ab for |x_a - x_b|^2 = r2, from a walk's per-particle constants."""
        return acc.alpha_g * acc.h * self.kernel.f(ti.sqrt(r2) * acc.inv_h)

    @ti.func
    def wall_density(self, j, k):
        """Density of wall particle j as seen by a fluid particle of phase k."""
        out = self.state.rho[j]
        if ti.static(self.n_phases > 1):
            out = self.state.rho_w[j][k]
        return out

    @ti.func
    def wall_pressure(self, j, k):
        out = self.state.p[j]
        if ti.static(self.n_phases > 1):
            out = self.state.p_w[j][k]
        return out

    @ti.func
    def wall_velocity(self, j, k):
        """The no-slip mirror velocity of wall particle j as seen by phase k."""
        out = self.state.v_ghost[j]
        if ti.static(self.n_phases > 1):
            for kk in ti.static(range(self.n_phases)):
                if k == kk:
                    for d in ti.static(range(self.dim)):
                        out[d] = self.state.v_ghost_k[j][kk, d]
        return out

    @ti.func
    def phase_of(self, i):
        """Phase index of particle i (a constant 0 in single-phase scenes)."""
        k = 0
        if ti.static(self.n_phases > 1):
            k = ti.cast(self.state.phase[i], ti.i32)
        return k

    @ti.func
    def _own(self, i):
        """Particle a's values, carried through the walk with its accumulators."""
        s = self.state
        k = self.phase_of(i)
        mu = self.ph[k].mu
        if ti.static(self.sgs):
            mu += s.mu_t[i]
        zero = ti.Vector.zero(self.real, self.dim)
        P = self.prm[None]
        return ti.Struct(k=k, rho=s.rho[i], p=s.p[i], v=s.v[i], mu=mu, m=self.ph[k].mass,
                         drho=0.0, a=zero, gv=ti.Matrix.zero(self.real, self.dim, self.dim),
                         # numerics.verlet_damping lagged: the damping parts of the sums, apart
                         a_d=zero, drho_d=0.0,
                         # run-time constants, read once per particle rather than per pair
                         support2=P.support2, inv_h=P.inv_h,
                         alpha_g=P.alpha * P.inv_h, volume=P.volume, h=P.h,
                         eta2h2=P.eta2h2, c_mu=P.c_mu, alpha_c0_h=P.alpha_c0_h, delta_c0_h=P.delta_c0_h,
                         hydro=self.ph[k].rho0 * P.inv_c02 * P.gravity, wall_fraction=0.0,
                         p_floor=P.p_b, rep2=P.rep2, rep_D=self.ph[k].rep_D,
                         # wall clearance: distance to the solid's surface and the normal there
                         sd=BIG, nrm=zero, half_dx=0.5 * P.dx,
                         # particle shifting: grad C and div r over the own phase and the walls
                         grad_c=zero, div_r=0.0, inv_w_dx=1.0 / self.kernel.f(P.dx * P.inv_h),
                         # numerics.wall_separation isolated: the fluid share of the support being summed
                         # (momentum walk) and the one of the step before (continuity walk)
                         fluid_share=0.0, share=self._share_of(i), isolated_share=P.isolated_share)

    @ti.func
    def _share_of(self, i):
        """Particle i's fluid share of the kernel support from the last momentum walk (wall_separation
        isolated), 1 where it is not kept."""
        out = ti.cast(1.0, self.real)
        if ti.static(self.wall_isolated):
            out = self.state.fluid_share[i]
        return out

    @ti.func
    def _self_share(self, i):
        """Particle i's own part of its fluid share of the support, V_a W(0)."""
        return self.ph[self.phase_of(i)].mass / self.state.rho[i] * self.prm[None].alpha * self.kernel.f(0.0)

    @ti.func
    def _own_like(self, acc: ti.template(), j):
        """Particle j's values and fresh accumulators, the run-time constants copied from another
        particle's (the pair-once walk: cheaper than reading them again for every pair)."""
        s = self.state
        out = acc  # a copy
        k = self.phase_of(j)
        out.k = k
        out.rho = s.rho[j]
        out.p = s.p[j]
        out.v = s.v[j]
        mu = self.ph[k].mu
        if ti.static(self.sgs):
            mu += s.mu_t[j]
        out.mu = mu
        out.m = self.ph[k].mass
        out.a = ti.Vector.zero(self.real, self.dim)
        if ti.static(self.lag):
            out.a_d = ti.Vector.zero(self.real, self.dim)
        out.wall_fraction = 0.0
        if ti.static(self.wall_isolated):
            out.fluid_share = 0.0
            out.share = s.fluid_share[j]
        if ti.static(self.clear):
            out.sd = BIG
            out.nrm = ti.Vector.zero(self.real, self.dim)
        if ti.static(self.shift):
            out.grad_c = ti.Vector.zero(self.real, self.dim)
            out.div_r = 0.0
        if ti.static(self.n_phases > 1):
            out.hydro = self.ph[k].rho0 * self.prm[None].inv_c02 * self.prm[None].gravity
            out.rep_D = self.ph[k].rep_D
        return out

    @ti.func
    def _neighbour(self, acc: ti.template(), j):
        """(m_b, rho_b, p_b, mu_b, is_wall, viscous coupling on) of neighbour j for particle a."""
        s = self.state
        kb = self.phase_of(j)
        rho_b = s.rho[j]
        m_b = self.ph[kb].mass
        mu_b = self.ph[kb].mu
        if ti.static(self.sgs):
            mu_b += s.mu_t[j]
        p_b = s.p[j]
        wall = False
        visc = True
        if ti.static(self.has_walls):
            if s.kind[j] == WALL:
                wall = True
                rho_b = self.wall_density(j, acc.k)
                p_b = self.wall_pressure(j, acc.k)
                m_b = rho_b * acc.volume
                mu_b = acc.mu
                visc = s.slip[j] == NO_SLIP
        return m_b, rho_b, p_b, mu_b, wall, visc

    # ------------------------------------------------------------------ step kernels
    @ti.func
    def _mirror_task(self, i, j, r, acc: ti.template()):
        s = self.state
        r2 = r.dot(r)
        if r2 < acc.support2 and s.kind[j] == FLUID:
            w = acc.alpha * self.kernel.f(ti.sqrt(r2) * acc.inv_h)
            vol = self.ph[self.phase_of(j)].mass / s.rho[j] * w
            acc.sw += vol
            acc.v += vol * s.v[j]
            acc.p += vol * s.p[j]

    @ti.func
    def _outlet(self):
        """Zero-gradient outlet: an outflow particle within 2h of the outlet plane takes the
        velocity and pressure of the fluid at its mirror image across the plane (Shepard
        interpolation); farther downstream it keeps what it has."""
        s = self.state
        P = self.prm[None]
        for i in range(s.n[None]):
            if s.kind[i] == OUTFLOW and s.x[i][0] < P.out_x0 + 2.0 * P.h:
                q = s.x[i]
                q[0] = 2.0 * P.out_x0 - q[0]
                acc = ti.Struct(sw=0.0, v=ti.Vector.zero(self.real, self.dim), p=0.0, support2=P.support2,
                                alpha=P.alpha, inv_h=P.inv_h)
                self.cells.for_each_neighbor(i, q, s.x, self._mirror_task, acc)
                if acc.sw > 0.1:
                    k = self.phase_of(i)
                    s.v[i] = acc.v / acc.sw
                    s.rho[i] = self.eos_rho(acc.p / acc.sw, self.ph[k].rho0, self.ph[k].B, self.ph[k].inv_gamma,
                                            P.p_b)

    @ti.func
    def _kick_drift_and_bin(self):
        s = self.state
        dt = self.prm[None].dt
        ti.loop_config(serialize=self.serial_light)
        for i in range(s.n[None]):
            kind = s.kind[i]
            if kind == FLUID:
                vh = s.v[i] + 0.5 * dt * s.a[i]
                s.v[i] = vh
                s.x[i] = self.wrap(s.x[i] + dt * vh)
            elif kind == INFLOW or kind == OUTFLOW:
                s.x[i] += dt * s.v[i]  # set by the boundary condition: they move as prescribed
            self.cells.count(i, s.x[i], kind != REMOVED)

    @ti.func
    def _verlet_update_and_bin(self):
        """numerics.integrator verlet (DualSPHysics' Verlet scheme, with the two steps' lengths): from the
        rates of the walk at t^n, x^{n+1} = x^n + dt v^n + dt^2/2 a^n, v^{n+1} = v^{n-1} + (dt + dt_prev) a^n
        and rho^{n+1} likewise, or on an Euler step v^n + dt a^n and rho^n + dt drho^n: every
        numerics.verlet_steps, after a start (no step before), and for a particle the air refill has just
        added (rho_prev < 0 marks it); then the binning count."""
        s = self.state
        P = self.prm[None]
        dt = P.dt
        span = dt + P.dt_prev
        # the filter's second difference for unequal steps: zero for any y linear in t, and
        # y^{n+1} - 2 y^n + y^{n-1} for equal ones
        w_new = 2.0 * P.dt_prev / span
        w_old = 2.0 * dt / span
        ti.loop_config(serialize=self.serial_light)
        for i in range(s.n[None]):
            kind = s.kind[i]
            if kind == FLUID:
                v = s.v[i]
                rho = s.rho[i]
                a = s.a[i]  # the rates of the walk at n: all of them, or with the damping apart
                drho = s.drho[i]
                a_now = a
                drho_now = drho
                if ti.static(self.lag):  # the leapfrog's damping from the walk before, an Euler step's from this
                    a_now = a + s.a_d[i]
                    a = a + s.a_d_old[i]
                    s.a_d_old[i] = s.a_d[i]
                    if ti.static(self.lag_dd):
                        drho_now = drho + s.drho_d[i]
                        drho = drho + s.drho_d_old[i]
                        s.drho_d_old[i] = s.drho_d[i]
                s.x[i] = self.wrap(s.x[i] + dt * v + (0.5 * dt * dt) * a_now)
                v_new = s.v_prev[i] + span * a
                rho_new = s.rho_prev[i] + span * drho
                # the Robert-Asselin filter (numerics.verlet_filter nu): y^n + nu (y^{n+1} - 2 y^n + y^{n-1}) is
                # the y^{n-1} of the next step, which damps the leapfrog's odd-even mode
                v_keep = v + P.ra_nu * (w_new * (v_new - v) - w_old * (v - s.v_prev[i]))
                rho_keep = rho + P.ra_nu * (w_new * (rho_new - rho) - w_old * (rho - s.rho_prev[i]))
                if P.euler > 0.0 or s.rho_prev[i] < 0.0:  # an Euler step: no y^{n-1} in it, so none to filter
                    v_new = v + dt * a_now
                    rho_new = rho + dt * drho_now
                    v_keep = v
                    rho_keep = rho
                s.v_prev[i] = v_keep
                s.rho_prev[i] = rho_keep
                s.v[i] = v_new
                s.rho[i] = rho_new
            self.cells.count(i, s.x[i], kind != REMOVED)

    # numerics.integrator verlet: the continuity and momentum sums of each pair within 2h in one walk
    @ti.func
    def _fused_once_task(self, i, j, r, acc: ti.template()):
        r2 = r.dot(r)
        if r2 < acc.support2 and r2 > 0.0:
            s = self.state
            fi = s.kind[i] == FLUID  # the moving particles: verlet runs no inflow region
            fj = s.kind[j] == FLUID
            if fi or fj:
                gradW = self.grad_w(acc, r, r2)  # once for both sums
                self._continuity_once_terms(i, j, r, r2, gradW, fi, fj, acc)
                self._momentum_once_terms(i, j, r, r2, gradW, fi, fj, acc)

    @ti.func
    def _fused_once_finish(self, i, acc: ti.template()):
        self._continuity_once_finish(i, acc)
        self._momentum_once_finish(i, acc)

    @ti.func
    def _fused_once(self):
        s = self.state
        ti.loop_config(serialize=self.serial_light)
        for i in range(s.n[None]):
            self._clear_continuity_sums(i)
            self._clear_momentum_sums(i)
        for colour in ti.static(range(self.cells.n_colours)):
            self.cells.for_each_pair_once(colour, s.n, s.x, self._own, self._fused_once_task,
                                          self._fused_once_finish, s.x)
        self._momentum_once_after()

    @ti.func
    def _midpoints(self):
        """x^{n+1/2} = x^{n+1} - dt/2 v for every particle in cell order (the continuity walk's
        positions; walls have v = 0 unless they slide, and stay put), so that the walk reads v_b only for
        the pairs within 2h."""
        s = self.state
        half_dt = 0.5 * self.prm[None].dt
        ti.loop_config(serialize=self.serial_light)
        for i in range(s.n[None]):
            if ti.static(self.moving_walls):
                s.x_mid[i] = s.x[i] - ti.select(s.kind[i] == WALL, 0.0, half_dt) * s.v[i]
            else:
                s.x_mid[i] = s.x[i] - half_dt * s.v[i]

    @ti.func
    def _continuity_task(self, i, j, r, acc: ti.template()):
        # r is the pair at the midpoint x^{n+1/2}: one test per candidate (a pre-test at x^{n+1}
        # would be a second unpredictable branch; the skin makes the two select the same pairs)
        r2 = r.dot(r)
        if r2 < acc.support2 and r2 > 0.0:
            self._continuity_pair(acc, j, self.state.v[j], r, r2)  # v_b zero for (static) walls

    @ti.func
    def _parts_in_tension(self, wall, p_fluid, d, p_floor, share, isolated_share):
        """numerics.wall_separation free: whether a pair stays out of Eq. 6, i.e. a wall pair whose ends move
        apart (d = v_ab . grad_a W_ab < 0) while the fluid end is in tension (p < p_b). A wall pushes and never
        pulls in the momentum sum (unless numerics.wall_tension), so only fluid neighbours stop such a
        particle's density falling by the wall's share of its support as it leaves the wall (0.21 rho0 for a
        lone particle leaving a floor, tests/test_walls.py). One-sided, and so not consistent: it biases flows
        along walls (docs/validation.md). With isolated, only for a fluid end whose fluid share of the support (the
        last momentum walk's sum_b V_b W_ab over its fluid neighbours and itself) is below
        numerics.isolated_share: a drop or a film with few neighbours, not the bulk along a wall.
        Called only where ti.static(self.wall_free)."""
        out = wall and d < 0.0 and p_fluid < p_floor
        if ti.static(self.wall_isolated):
            out = out and share < isolated_share
        return out

    @ti.func
    def _continuity_pair(self, acc: ti.template(), j, v_b, rm, r2):
        m_b, rho_b, p_b, mu_b, wall, visc = self._neighbour(acc, j)
        gradW = self.grad_w(acc, rm, r2)
        m_c = m_b
        if ti.static(self.mass_mod != "none"):
            if not wall and self.phase_of(j) != acc.k:
                m_c = self._cross_phase_mass(acc.rho, m_b, rho_b)
        enters = True
        if ti.static(self.wall_free):
            enters = not self._parts_in_tension(wall, acc.p, (acc.v - v_b).dot(gradW), acc.p_floor, acc.share,
                                                acc.isolated_share)
        if enters:
            if ti.static(self.continuity == "eq6"):
                acc.drho += terms.continuity_eq6(m_c, acc.v - v_b, gradW)
            elif ti.static(self.continuity == "eq5"):
                acc.drho += terms.continuity_eq5(m_c, v_b, gradW)
            else:
                acc.drho += terms.continuity_volume(acc.rho, m_b / rho_b, acc.v - v_b, gradW)
        if ti.static(self.dd):
            same = not wall
            if ti.static(self.n_phases > 1):
                same = same and self.phase_of(j) == acc.k
            if same:
                # hydrostatic density difference rho_H,a - rho_H,b = rho0 g.r_ab / c0^2
                acc.drho += terms.density_diffusion(acc.delta_c0_h, m_b / rho_b, acc.rho, rho_b, acc.hydro.dot(rm),
                                                    rm, r2, acc.eta2h2, gradW)
        if ti.static(self.sgs):
            if visc:
                v_v = v_b
                if wall:
                    v_v = self.wall_velocity(j, acc.k)  # a no-slip wall's mirrored velocity
                acc.gv += terms.velocity_gradient(m_b / rho_b, acc.v - v_v, gradW)

    @ti.func
    def _cross_phase_mass(self, rho_a, m_b, rho_b):
        """m_b in Eq. 6 of a pair across the interface (numerics.mass_modification): rho_a V_b, or with
        'light' the smaller of that and m_b."""
        m_c = rho_a * m_b / rho_b
        if ti.static(self.mass_mod == "light"):
            m_c = ti.min(m_c, m_b)
        return m_c

    @ti.func
    def _continuity_mass(self, j, k):
        """m_b of neighbour j in Eq. 6 as seen by a fluid particle of phase k (a wall's from its
        extrapolated density)."""
        m_b = self.ph[self.phase_of(j)].mass
        if ti.static(self.has_walls):
            if self.state.kind[j] == WALL:
                m_b = self.wall_density(j, k) * self.prm[None].volume
        return m_b

    # the pair-once continuity walk (runtime.pair_walk once, Eq. 6): each pair within 2h at the midpoints
    # found once, v_ab . grad_a W_ab shared by both ends, and so are the density diffusion's flux
    # (antisymmetric: what a gains, b loses, each times the other's volume) and the SGS's v_ab (x) grad W
    @ti.func
    def _continuity_once_task(self, i, j, r, acc: ti.template()):
        r2 = r.dot(r)
        if r2 < acc.support2 and r2 > 0.0:
            fi = self.state.kind[i] == FLUID
            fj = self.state.kind[j] == FLUID
            if fi or fj:
                self._continuity_once_terms(i, j, r, r2, self.grad_w(acc, r, r2), fi, fj, acc)

    @ti.func
    def _continuity_once_terms(self, i, j, r, r2, gradW, fi, fj, acc: ti.template()):
        """The pair's parts for its fluid ends fi, fj (one at least), grad_a W_ab given."""
        s = self.state
        d = (acc.v - s.v[j]).dot(gradW)  # the same from b: both signs turn
        if ti.static(self.wall_free):
            if not (fi and fj):  # one end is not fluid: a wall, or an inflow or outflow particle
                is_wall = s.kind[i] == WALL or s.kind[j] == WALL
                p_fluid = ti.select(fi, acc.p, s.p[j])
                share = acc.share
                if ti.static(self.wall_isolated):
                    share = ti.select(fi, acc.share, s.fluid_share[j])
                if self._parts_in_tension(is_wall, p_fluid, d, acc.p_floor, share, acc.isolated_share):
                    d = 0.0
        kj = self.phase_of(j)
        if ti.static(self.mass_mod == "none" and not self.dd and not self.sgs):
            # Eq. 6 alone: each mass looked up only for the end that moves (looking up both
            # measured 4 to 7 % slower in the jittered dam break, side by side)
            if fi:
                acc.drho += self._continuity_mass(j, acc.k) * d
            if fj:
                s.drho[j] = s.drho[j] + self._continuity_mass(i, kj) * d  # no other thread writes j
        else:
            m_j = self._continuity_mass(j, acc.k)  # j's mass in i's sum
            m_i = self._continuity_mass(i, kj)  # i's mass in j's sum
            rho_j = s.rho[j]
            wall = False
            if ti.static(self.has_walls):
                wall = s.kind[i] == WALL or s.kind[j] == WALL
            if ti.static(self.mass_mod != "none"):
                if not wall and kj != acc.k:
                    mc_j = self._cross_phase_mass(acc.rho, m_j, rho_j)  # rho_a V_b in place of m_b
                    m_i = self._cross_phase_mass(rho_j, m_i, acc.rho)
                    m_j = mc_j
            gi = m_j * d
            gj = m_i * d
            if ti.static(self.dd):
                if not wall and kj == acc.k:
                    # Fourtakas et al.'s flux of rho - rho_H between a and b (the same phase, the
                    # same hydrostatic gradient): +X V_b to a, -X V_a to b
                    x_ab = terms.density_diffusion(acc.delta_c0_h, 1.0, acc.rho, rho_j, acc.hydro.dot(r),
                                                   r, r2, acc.eta2h2, gradW)
                    if ti.static(self.lag_dd):
                        if fi:
                            acc.drho_d += x_ab * self.ph[kj].mass / rho_j
                        if fj:
                            s.drho_d[j] = s.drho_d[j] - x_ab * acc.m / acc.rho
                    else:
                        gi += x_ab * self.ph[kj].mass / rho_j
                        gj -= x_ab * acc.m / acc.rho
            if fi:
                acc.drho += gi
            if fj:
                s.drho[j] = s.drho[j] + gj  # strip colours: no other thread writes j
            if ti.static(self.sgs):
                self._grad_v_once(i, j, fi, fj, kj, rho_j, gradW, acc)

    @ti.func
    def _grad_v_once(self, i, j, fi, fj, kj, rho_j, gradW, acc: ti.template()):
        """Both ends' parts of grad v = sum_b V_b (v_b - v_a) (x) grad_a W_ab (the sub-grid viscosity): for
        two fluid particles -V_b v_ab (x) grad W to a and -V_a v_ab (x) grad W to b (both signs turn); a wall
        end enters with its volume and, where no-slip, its mirrored velocity as seen by the fluid end's
        phase; a free-slip wall not at all."""
        s = self.state
        if fi and fj:
            v_ab = acc.v - s.v[j]
            acc.gv += terms.velocity_gradient(self.ph[kj].mass / rho_j, v_ab, gradW)
            self.grad_v[j] = self.grad_v[j] + terms.velocity_gradient(acc.m / acc.rho, -v_ab, -gradW)
        elif fi:
            V_j, v_j, visc = self._sgs_far_end(j, acc.k, rho_j)
            if visc:
                acc.gv += terms.velocity_gradient(V_j, acc.v - v_j, gradW)
        elif fj:
            V_i, v_i, visc = self._sgs_far_end(i, kj, acc.rho)
            if visc:  # grad_b W_ba = -grad W
                self.grad_v[j] = self.grad_v[j] + terms.velocity_gradient(V_i, s.v[j] - v_i, -gradW)

    @ti.func
    def _sgs_far_end(self, j, k, rho_j):
        """(V_b, the velocity b enters grad v with, whether it enters) of a particle j that does not move by
        the walk's sums (a wall, an inflow or outflow particle) seen from a fluid particle of phase k."""
        s = self.state
        V = self.ph[self.phase_of(j)].mass / rho_j
        v = s.v[j]
        visc = True
        if ti.static(self.has_walls):
            if s.kind[j] == WALL:
                V = self.prm[None].volume
                v = self.wall_velocity(j, k)
                visc = s.slip[j] == NO_SLIP
        return V, v, visc

    @ti.func
    def _wall_distance(self, x):
        """The distance to the nearest solid surface at x: (bi/tri)linear in the raster, clamped at its edges."""
        P = self.prm[None]
        g = (x - P.wd_origin) * P.wd_inv
        base = ti.Vector.zero(ti.i32, self.dim)
        f = ti.Vector.zero(self.real, self.dim)
        for a in ti.static(range(self.dim)):
            n = self.wall_dist.shape[a]
            base[a] = ti.min(ti.max(ti.cast(ti.floor(g[a]), ti.i32), 0), n - 2)
            f[a] = ti.min(ti.max(g[a] - base[a], 0.0), 1.0)
        d = ti.cast(0.0, self.real)
        for c in ti.static(ti.grouped(ti.ndrange(*([2] * self.dim)))):
            w = ti.cast(1.0, self.real)
            for a in ti.static(range(self.dim)):
                w *= f[a] if c[a] == 1 else 1.0 - f[a]
            d += w * self.wall_dist[base + c]
        return d

    @ti.func
    def _sgs_length2(self, x):
        """l^2 of the sub-grid viscosity at x: (Cs dx)^2, or with numerics.sgs.mixing_length
        max(Cs dx, min(kappa d, mixing_length))^2, d the distance to the nearest solid surface."""
        P = self.prm[None]
        l2 = P.cs_dx2
        if ti.static(self.mixing):
            lm = ti.min(P.kappa * self._wall_distance(x), P.ml_max)
            l2 = ti.max(l2, lm * lm)
        return l2

    @ti.func
    def _continuity_once_finish(self, i, acc: ti.template()):
        if self.state.kind[i] == FLUID:
            self.state.drho[i] = self.state.drho[i] + acc.drho
            if ti.static(self.lag_dd):
                self.state.drho_d[i] = self.state.drho_d[i] + acc.drho_d
            if ti.static(self.sgs):
                self.grad_v[i] = self.grad_v[i] + acc.gv

    @ti.func
    def _continuity_once(self):
        s = self.state
        ti.loop_config(serialize=self.serial_light)
        for i in range(s.n[None]):
            self._clear_continuity_sums(i)
        for colour in ti.static(range(self.cells.n_colours)):
            # strips and rows from the binned x^{n+1}, pairs at the midpoints
            self.cells.for_each_pair_once(colour, s.n, s.x, self._own, self._continuity_once_task,
                                          self._continuity_once_finish, s.x_mid)
        if ti.static(self.sgs):
            ti.loop_config(serialize=self.serial_light)
            for i in range(s.n[None]):
                if s.kind[i] == FLUID:
                    s.mu_t[i] = terms.smagorinsky_mu_t(s.rho[i], self._sgs_length2(s.x[i]), self.grad_v[i])
                else:  # an inflow or outflow neighbour adds its phase's viscosity only (walls take a's)
                    s.mu_t[i] = 0.0

    @ti.func
    def _clear_continuity_sums(self, i):
        """Particle i's continuity sums before a pair-once walk adds to them from both ends."""
        self.state.drho[i] = 0.0
        if ti.static(self.lag_dd):
            self.state.drho_d[i] = 0.0
        if ti.static(self.sgs):
            self.grad_v[i] = ti.Matrix.zero(self.real, self.dim, self.dim)

    @ti.func
    def _continuity(self):
        if ti.static(self.continuity_once):
            self._continuity_once()
        else:
            self._continuity_gather()

    @ti.func
    def _continuity_gather(self):
        s = self.state
        for i in range(s.n[None]):
            if s.kind[i] == FLUID:
                acc = self._own(i)
                self.cells.for_each_neighbor(i, s.x_mid[i], s.x_mid, self._continuity_task, acc)
                s.drho[i] = acc.drho
                if ti.static(self.sgs):
                    s.mu_t[i] = terms.smagorinsky_mu_t(acc.rho, self._sgs_length2(s.x[i]), acc.gv)
            elif ti.static(self.sgs):  # an inflow or outflow neighbour adds its phase's viscosity only
                s.mu_t[i] = 0.0

    @ti.func
    def _wall_task(self, i, j, r, acc: ti.template()):
        s = self.state
        r2 = r.dot(r)
        if r2 < acc.support2 and s.kind[j] != WALL:
            w = acc.alpha * self.kernel.f(ti.sqrt(r2) * acc.inv_h)
            if ti.static(self.n_phases == 1):
                acc.sw += w
                acc.sp += s.p[j] * w
                acc.srr += s.rho[j] * r * w
                acc.sv += s.v[j] * w
            else:
                kb = self.phase_of(j)
                for k in ti.static(range(self.n_phases)):
                    if kb == k:
                        acc.sw[k] += w
                        acc.sp[k] += s.p[j] * w
                        for d in ti.static(range(self.dim)):
                            acc.srr[k, d] += s.rho[j] * r[d] * w
                            acc.sv[k, d] += s.v[j][d] * w

    @ti.func
    def _update_and_walls(self, advance):
        """rho^{n+1} and the fluid pressure, then the wall condition (Adami, Hu and Adams 2012):
        p_w = (sum_f p_f W_wf + g . sum_f rho_f r_wf W_wf) / sum_f W_wf  (static walls),
        v_w = -sum_f v*_f W_wf / sum_f W_wf (no-slip mirror), rho_w,k from the inverse EOS."""
        s = self.state
        P = self.prm[None]
        ti.loop_config(serialize=self.serial_light)
        for i in range(s.n[None]):
            if s.kind[i] != WALL:
                k = self.phase_of(i)
                if advance and s.kind[i] == FLUID:
                    s.rho[i] += P.dt * s.drho[i]
                s.p[i] = self.eos_p(s.rho[i], self.ph[k].rho0, self.ph[k].B, self.ph[k].gamma, P.p_b)
        if ti.static(self.has_walls):
            for i in range(s.n[None]):
                if s.kind[i] == WALL:
                    if ti.static(self.n_phases == 1):
                        self._wall_single(i)
                    else:
                        self._wall_multi(i)

    @ti.func
    def _wall_own_velocity(self, i):
        """Wall particle i's own velocity u_w: that of its sliding solid (solids[].velocity; the particle stays
        put), zero for a wall at rest. It is what the viscous terms see where no fluid is near."""
        out = ti.Vector.zero(self.real, self.dim)
        if ti.static(self.moving_walls):
            out = self.state.v[i]
        return out

    @ti.func
    def _no_slip_mirror(self, i, v_f):
        """The velocity no-slip wall particle i shows the viscous terms, 2 u_w - v_f (Adami, Hu and Adams 2012),
        v_f the fluid's velocity extrapolated to it; -v_f for a wall at rest."""
        out = -v_f
        if ti.static(self.moving_walls):
            out = 2.0 * self.state.v[i] - v_f
        return out

    @ti.func
    def _wall_single(self, i):
        s = self.state
        P = self.prm[None]
        zero = ti.Vector.zero(self.real, self.dim)
        acc = ti.Struct(sw=0.0, sp=0.0, srr=zero, sv=zero, support2=P.support2, alpha=P.alpha, inv_h=P.inv_h)
        self.cells.for_each_neighbor(i, s.x[i], s.x, self._wall_task, acc)
        pw = P.p_b
        vw = self._wall_own_velocity(i)
        if acc.sw > 0.0:
            pw = (acc.sp + P.gravity.dot(acc.srr)) / acc.sw
            if s.slip[i] == NO_SLIP:
                vw = self._no_slip_mirror(i, acc.sv / acc.sw)
        s.p[i] = pw
        s.v_ghost[i] = vw
        s.rho[i] = self.eos_rho(pw, self.ph[0].rho0, self.ph[0].B, self.ph[0].inv_gamma, P.p_b)

    @ti.func
    def _wall_multi(self, i):
        """Each phase sees the wall extrapolated from its own particles (the water's steep
        hydrostatic gradient must not reach the air), or from all fluid where that phase has
        no particle near the wall."""
        s = self.state
        P = self.prm[None]
        NP = ti.static(self.n_phases)
        acc = ti.Struct(sw=ti.Vector.zero(self.real, NP), sp=ti.Vector.zero(self.real, NP),
                        srr=ti.Matrix.zero(self.real, NP, self.dim), sv=ti.Matrix.zero(self.real, NP, self.dim),
                        support2=P.support2, alpha=P.alpha, inv_h=P.inv_h)
        self.cells.for_each_neighbor(i, s.x[i], s.x, self._wall_task, acc)
        sw_all = acc.sw.sum()
        sp_all = acc.sp.sum()
        srr_all = ti.Vector.zero(self.real, self.dim)
        sv_all = ti.Vector.zero(self.real, self.dim)
        for k in ti.static(range(NP)):
            for d in ti.static(range(self.dim)):
                srr_all[d] += acc.srr[k, d]
                sv_all[d] += acc.sv[k, d]
        for k in ti.static(range(NP)):
            sw, sp, srr, sv = sw_all, sp_all, srr_all, sv_all
            if acc.sw[k] > 0.0:
                sw = acc.sw[k]
                sp = acc.sp[k]
                for d in ti.static(range(self.dim)):
                    srr[d] = acc.srr[k, d]
                    sv[d] = acc.sv[k, d]
            pw = P.p_b
            vw = self._wall_own_velocity(i)
            if sw > 0.0:
                pw = (sp + P.gravity.dot(srr)) / sw
                if s.slip[i] == NO_SLIP:
                    vw = self._no_slip_mirror(i, sv / sw)
            s.p_w[i][k] = pw
            s.rho_w[i][k] = self.eos_rho(pw, self.ph[k].rho0, self.ph[k].B, self.ph[k].inv_gamma, P.p_b)
            for d in ti.static(range(self.dim)):
                s.v_ghost_k[i][k, d] = vw[d]
        s.p[i] = s.p_w[i][0]
        s.rho[i] = s.rho_w[i][0]

    @ti.func
    def _momentum_task(self, i, j, r, acc: ti.template()):
        r2 = r.dot(r)
        if r2 < acc.support2 and r2 > 0.0:
            self._momentum_pair(acc, j, r, r2)

    @ti.func
    def _momentum_pair(self, acc: ti.template(), j, r, r2):
        """What neighbour j within the support adds to particle a's sums (r = x_a - x_j)."""
        self._momentum_pair_g(acc, j, r, r2, self.grad_w(acc, r, r2))

    @ti.func
    def _momentum_pair_g(self, acc: ti.template(), j, r, r2, gradW):
        """_momentum_pair with grad_a W_ab given."""
        s = self.state
        m_b, rho_b, p_b, mu_b, wall, visc = self._neighbour(acc, j)
        p_a = acc.p
        if ti.static(self.has_walls and not self.wall_tension):
            if wall:
                # a wall pushes and never pulls: with the tension of a free surface next to it
                # (p < 0), the pair would draw the fluid into the wall layers
                p_a = ti.max(p_a, acc.p_floor)
                p_b = ti.max(p_b, acc.p_floor)
        acc.a += self.pressure_term(acc.m, m_b, acc.rho, rho_b, p_a, p_b, gradW)
        if ti.static(self.wall_rep):
            if wall and r2 < acc.rep2:
                # Monaghan (1994) boundary force, (p1, p2) = (4, 2): zero at r0, repulsive inside
                q2 = acc.rep2 / r2
                acc.a += (acc.rep_D * (q2 * q2 - q2) / r2) * r
        if ti.static(self.clear):
            if wall:
                self._clearance_pair(acc, j, r)
        if visc:
            v_v = s.v[j]
            if ti.static(self.has_walls):
                if wall:
                    v_v = self.wall_velocity(j, acc.k)
            self._add_damping(acc, terms.viscous_kajtar_monaghan(m_b, acc.rho, rho_b, acc.mu, mu_b, acc.v - v_v, r,
                                                                 r2, acc.h, acc.eta2h2, acc.c_mu, gradW))
        if ti.static(self.av and self.av_walls):
            # v_b = 0 for a wall at rest, u_w for a sliding one; a free-slip wall exerts no tangential stress,
            # so it takes no part in the artificial viscosity either
            if visc:
                self._add_damping(acc, terms.artificial_viscosity_monaghan(m_b, acc.rho, rho_b, acc.v - s.v[j], r,
                                                                           r2, acc.alpha_c0_h, acc.eta2h2, gradW))
        if ti.static(self.av and not self.av_walls):
            # numerics.artificial_viscosity_walls false: pairs of fluid particles only (a separate
            # branch, so that the default compiles the same kernel as before the switch existed)
            if visc and not wall:
                self._add_damping(acc, terms.artificial_viscosity_monaghan(m_b, acc.rho, rho_b, acc.v - s.v[j], r,
                                                                           r2, acc.alpha_c0_h, acc.eta2h2, gradW))
        if ti.static(self.shift):
            same = True
            if ti.static(self.n_phases > 1):
                same = wall or self.phase_of(j) == acc.k
            if same:
                V_b = m_b / rho_b  # a wall particle's m_b / rho_b is the lattice volume
                acc.grad_c += V_b * self._shift_gradient(acc, r2, gradW)
                acc.div_r -= V_b * r.dot(gradW)
        if ti.static(self.escape_test):
            if wall:
                acc.wall_fraction += acc.volume * acc.alpha_g * self.kernel.f(ti.sqrt(r2) * acc.inv_h) * acc.h
        if ti.static(self.wall_isolated):
            if not wall:  # any fluid, inflow or outflow neighbour, of any phase
                acc.fluid_share += m_b / rho_b * self.w(acc, r2)

    @ti.func
    def _add_damping(self, acc: ti.template(), f):
        """A damping term's acceleration (viscosity, artificial viscosity) to a's sum, or with
        numerics.verlet_damping lagged to its damping sum."""
        if ti.static(self.lag):
            acc.a_d += f
        else:
            acc.a += f

    @ti.func
    def _clearance_pair(self, acc: ti.template(), j, r):
        """The solid as the union of its wall particles' lattice cells (squares of side dx): the
        distance of particle a to the surface is the least distance to one of those cells, and
        the normal points from that cell's nearest point to a. Inside a cell (a has got into the
        wall layer), the wall particle's own depth and surface normal say where the surface is.
        Each wall neighbour gives a distance and a normal, and the least distance wins, so the
        result does not depend on the order of the neighbours (the pair-once walk merges partial
        results)."""
        s = self.state
        q = ti.abs(r) - acc.half_dx
        out = ti.max(q, 0.0)
        d_out = out.norm()
        d = d_out + ti.min(q.max(), 0.0)
        if d_out > 0.0:
            if d <= acc.sd:
                nrm = ti.Vector.zero(self.real, self.dim)
                for a in ti.static(range(self.dim)):
                    nrm[a] = ti.math.sign(r[a]) * out[a] / d_out
                if self._nearer(d, nrm, acc.sd, acc.nrm):
                    acc.sd = d
                    acc.nrm = nrm
        else:
            nrm = s.wall_n[j]
            d_in = ti.min(s.wall_sd[j] + r.dot(nrm), d)
            if self._nearer(d_in, nrm, acc.sd, acc.nrm):
                acc.sd = d_in
                acc.nrm = nrm

    @ti.func
    def _nearer(self, d, nrm, sd, nrm_sd):
        """Whether the surface point (d, nrm) comes before (sd, nrm_sd): the smaller distance, a tie
        (a particle as far from two faces of a corner) broken by the normals' components, so that
        the nearest of a set does not depend on the order in which it is taken."""
        out = d < sd
        if d == sd:
            decided = False
            for a in ti.static(range(self.dim)):
                if not decided and nrm[a] != nrm_sd[a]:
                    out = nrm[a] > nrm_sd[a]
                    decided = True
        return out

    @ti.func
    def _shift_gradient(self, acc: ti.template(), r2, gradW):
        """grad W with the anti-clustering factor 1 + 0.2 (W_ab / W(dx))^4 (Sun et al. 2017): a pair's
        part of grad C, per unit neighbour volume."""
        wq = self.kernel.f(ti.sqrt(r2) * acc.inv_h) * acc.inv_w_dx
        wq2 = wq * wq
        return (1.0 + 0.2 * wq2 * wq2) * gradW

    @ti.func
    def _shift_fade(self, div_r):
        """Full shift in the interior (div r = d), none where the support is cut off by a free
        surface or another phase (div r about d/2), a linear fade between."""
        return ti.min(ti.max((div_r - (self.dim - 0.5)) * 2.0, 0.0), 1.0)

    @ti.func
    def _moves(self, i):
        """Whether the momentum walk gives particle i an acceleration (fluid; inflow particles too,
        so that they kick correctly once they become fluid)."""
        kind = self.state.kind[i]
        out = kind == FLUID
        if ti.static(self.has_inflow):
            out = out or kind == INFLOW
        return out

    # the pair-once momentum walk (runtime.pair_walk: once): every pair of neighbours is found once
    # and both ends get their part: the same terms as in the gather walk, the viscous ones shared (_momentum_both)
    @ti.func
    def _momentum_once_task(self, i, j, r, acc: ti.template()):
        r2 = r.dot(r)
        if r2 < acc.support2 and r2 > 0.0:
            mi = self._moves(i)
            mj = self._moves(j)
            if mi or mj:
                self._momentum_once_terms(i, j, r, r2, self.grad_w(acc, r, r2), mi, mj, acc)

    @ti.func
    def _momentum_once_terms(self, i, j, r, r2, gradW, mi, mj, acc: ti.template()):
        """Both ends' parts of the momentum sums of a pair within 2h, for its moving ends mi, mj (one at
        least), grad_a W_ab given."""
        if mi and mj:
            self._momentum_both(acc, j, r, r2, gradW)
        elif mi:
            self._momentum_pair_g(acc, j, r, r2, gradW)
        else:
            acc_j = self._own_like(acc, j)
            self._momentum_pair_g(acc_j, i, -r, r2, -gradW)
            self._add_sums(j, acc_j)

    @ti.func
    def _momentum_both(self, acc: ti.template(), j, r, r2, gradW):
        """Both ends of a pair of moving particles (no wall): the pressure term of the gather walk for a
        and, with the roles swapped, for b (the paper's form is not antisymmetric); the viscosity and
        the artificial viscosity from one scalar C, m_b C grad W for a and -m_a C grad W for b
        (terms.viscous_pair_scalar: the momentum walk 0.79 to 0.96 of its time on one thread,
        docs/benchmarks.md, section momentum_shared)."""
        s = self.state
        m_b, rho_b, p_b, mu_b, _, _ = self._neighbour(acc, j)  # j is no wall here
        v_ab = acc.v - s.v[j]
        fa = self.pressure_term(acc.m, m_b, acc.rho, rho_b, acc.p, p_b, gradW)
        fb = self.pressure_term(m_b, acc.m, rho_b, acc.rho, p_b, acc.p, -gradW)
        c = terms.viscous_pair_scalar(acc.rho, rho_b, acc.mu, mu_b, v_ab.dot(r), r2, acc.h, acc.eta2h2,
                                      acc.c_mu, acc.alpha_c0_h, self.av)
        if ti.static(self.lag):
            acc.a_d += (m_b * c) * gradW
            s.a_d[j] = s.a_d[j] - (acc.m * c) * gradW
        else:
            fa += (m_b * c) * gradW
            fb -= (acc.m * c) * gradW
        acc.a += fa
        s.a[j] = s.a[j] + fb  # no atomics: the strip colours keep j to one thread
        if ti.static(self.shift):
            same = True
            if ti.static(self.n_phases > 1):
                same = self.phase_of(j) == acc.k
            if same:  # as in _momentum_pair, from both ends: V_b for a, V_a for b
                g = self._shift_gradient(acc, r2, gradW)
                rg = r.dot(gradW)
                V_b = m_b / rho_b
                V_a = acc.m / acc.rho
                acc.grad_c += V_b * g
                acc.div_r -= V_b * rg
                s.grad_c[j] = s.grad_c[j] - V_a * g
                self.div_r[j] = self.div_r[j] - V_a * rg
        if ti.static(self.wall_isolated):  # V_b W_ab to a's fluid share, V_a W_ab to b's
            w = self.w(acc, r2)
            acc.fluid_share += m_b / rho_b * w
            s.fluid_share[j] = s.fluid_share[j] + acc.m / acc.rho * w

    @ti.func
    def _add_sums(self, i, acc: ti.template()):
        """Add a part of particle i's pair sums (those found from one end of its pairs) to its
        fields; no atomics: the strip colours keep i to one thread."""
        s = self.state
        s.a[i] = s.a[i] + acc.a
        if ti.static(self.lag):
            s.a_d[i] = s.a_d[i] + acc.a_d
        if ti.static(self.escape_test):
            self.wall_frac[i] = self.wall_frac[i] + acc.wall_fraction
        if ti.static(self.wall_isolated):
            s.fluid_share[i] = s.fluid_share[i] + acc.fluid_share
        if ti.static(self.clear):
            if self._nearer(acc.sd, acc.nrm, s.wall_sd[i], s.wall_n[i]):
                s.wall_sd[i] = acc.sd
                s.wall_n[i] = acc.nrm
        if ti.static(self.shift):
            s.grad_c[i] = s.grad_c[i] + acc.grad_c
            self.div_r[i] = self.div_r[i] + acc.div_r

    @ti.func
    def _momentum_once_finish(self, i, acc: ti.template()):
        if self._moves(i):
            self._add_sums(i, acc)

    @ti.func
    def _momentum_once(self):
        s = self.state
        ti.loop_config(serialize=self.serial_light)
        for i in range(s.n[None]):
            self._clear_momentum_sums(i)
        for colour in ti.static(range(self.cells.n_colours)):
            self.cells.for_each_pair_once(colour, s.n, s.x, self._own, self._momentum_once_task,
                                          self._momentum_once_finish, s.x)
        self._momentum_once_after()

    @ti.func
    def _clear_momentum_sums(self, i):
        """Particle i's momentum sums before a pair-once walk adds to them from both ends (gravity to start
        the acceleration with)."""
        s = self.state
        if self._moves(i):
            s.a[i] = self.prm[None].gravity
            if ti.static(self.lag):
                s.a_d[i] = ti.Vector.zero(self.real, self.dim)
            if ti.static(self.escape_test):
                self.wall_frac[i] = 0.0
            if ti.static(self.wall_isolated):
                s.fluid_share[i] = self._self_share(i)
            if ti.static(self.clear):
                s.wall_sd[i] = BIG
                s.wall_n[i] = ti.Vector.zero(self.real, self.dim)
            if ti.static(self.shift):
                s.grad_c[i] = ti.Vector.zero(self.real, self.dim)
                self.div_r[i] = 0.0

    @ti.func
    def _momentum_once_after(self):
        """What the pair-once momentum walk's sums give once complete: the shift faded near free surfaces,
        the particles driven into a wall layer deleted."""
        s = self.state
        if ti.static(self.escape_test or self.shift):
            ti.loop_config(serialize=self.serial_light)
            for i in range(s.n[None]):
                if ti.static(self.shift):
                    if self._moves(i):
                        s.grad_c[i] = self._shift_fade(self.div_r[i]) * s.grad_c[i]
                if ti.static(self.escape_test):
                    self._remove_if_escaped(i, self.phase_of(i), self.wall_frac[i])

    @ti.func
    def _remove_if_escaped(self, i, k, wall_fraction):
        """A light particle driven into a wall layer (most of its support is wall) has escaped the
        fluid: it is deleted and counted, as if it had left the domain."""
        if wall_fraction > WALL_FRACTION_ESCAPED and self.state.kind[i] == FLUID:
            for kk in ti.static(self.remove_escaped):
                if k == kk:
                    self.state.kind[i] = ti.cast(REMOVED, ti.u8)
                    ti.atomic_add(self.removed_why[kk, WHY_WALL], 1)

    @ti.func
    def _momentum(self):
        if ti.static(self.pair_once):
            self._momentum_once()
        else:
            self._momentum_gather()

    @ti.func
    def _momentum_gather(self):
        s = self.state
        g = self.prm[None].gravity
        for i in range(s.n[None]):
            # inflow particles get a too, so that they kick correctly once they become fluid
            if s.kind[i] == FLUID or (ti.static(self.has_inflow) and s.kind[i] == INFLOW):
                acc = self._own(i)
                self.cells.for_each_neighbor(i, s.x[i], s.x, self._momentum_task, acc)
                s.a[i] = acc.a + g
                if ti.static(self.wall_isolated):
                    s.fluid_share[i] = self._self_share(i) + acc.fluid_share
                if ti.static(self.clear):
                    s.wall_sd[i] = acc.sd
                    s.wall_n[i] = acc.nrm
                if ti.static(self.shift):
                    s.grad_c[i] = self._shift_fade(acc.div_r) * acc.grad_c
                if ti.static(self.escape_test):
                    self._remove_if_escaped(i, acc.k, acc.wall_fraction)

    @ti.func
    def _kick(self, advance):
        """Second half kick, the guard, and the maxima for the next step's limits."""
        s = self.state
        P = self.prm[None]
        vmax2 = 0.0
        amax2 = 0.0
        numax = 0.0
        bad = NONE
        ti.loop_config(serialize=self.serial_light)
        for i in range(s.n[None]):
            if s.kind[i] == FLUID:
                k = self.phase_of(i)
                if advance:
                    s.v[i] += 0.5 * P.dt * s.a[i]
                if ti.static(self.shift):
                    if advance:
                        # particle shifting (numerics.shifting): D = A h U dt, U the largest speed of
                        # the step before, as in the delta+-SPH of Sun et al. (2017)
                        s.x[i] = self.wrap(s.x[i] - (P.shift_Ah * P.shift_u * P.dt) * s.grad_c[i])
                if ti.static(self.clear):
                    # inelastic contact: back to the clearance along the normal, no velocity into the wall
                    sd = s.wall_sd[i]
                    if sd < P.clear:
                        nrm = s.wall_n[i]
                        s.x[i] = self.wrap(s.x[i] + (P.clear - sd) * nrm)
                        vn = s.v[i].dot(nrm)
                        if vn < 0.0:
                            s.v[i] -= vn * nrm
                        ti.atomic_add(self.contacts[k], 1)
                xi = s.x[i]
                rho = s.rho[i]
                v2 = s.v[i].dot(s.v[i])
                a_all = s.a[i]
                if ti.static(self.lag):
                    a_all += s.a_d[i]
                a2 = a_all.dot(a_all)
                ok = ti.abs(v2) < BIG and ti.abs(a2) < BIG and ti.abs(rho) < BIG
                inside = True
                for d in ti.static(range(self.dim)):
                    inside = inside and xi[d] >= P.lo[d] and xi[d] <= P.hi[d]
                ratio = rho / self.ph[k].rho0
                in_band = ratio >= self.ph[k].band_lo and ratio <= self.ph[k].band_hi
                if ti.static(len(self.remove_escaped) > 0):
                    # a light particle that left the domain, was crushed or stretched out of its
                    # density band, or outran the sound speed (outside what a weakly compressible
                    # model describes) is deleted and counted instead of stopping the run
                    if not (inside and in_band and ok and v2 < P.c0 * P.c0):
                        why = WHY_SPEED
                        if not inside:
                            why = WHY_DOMAIN
                        elif not in_band:
                            why = WHY_DENSITY
                        for kk in ti.static(self.remove_escaped):
                            if k == kk:
                                s.kind[i] = ti.cast(REMOVED, ti.u8)
                                ti.atomic_add(self.removed_why[kk, why], 1)
                ok = ok and inside and in_band
                if s.kind[i] == REMOVED:
                    ok = True
                    v2 = 0.0
                    a2 = 0.0
                if not ok:
                    ti.atomic_min(bad, i)
                ti.atomic_max(vmax2, v2)
                ti.atomic_max(amax2, a2)
                if s.kind[i] != REMOVED:  # a deleted particle limits no step (its density may be out of band)
                    mu = self.ph[k].mu
                    if ti.static(self.sgs):
                        mu += s.mu_t[i]
                    ti.atomic_max(numax, mu / rho)
                if ti.static(self.has_outflow):
                    if s.kind[i] == FLUID and xi[0] >= P.out_x0:
                        s.kind[i] = ti.cast(OUTFLOW, ti.u8)  # it keeps the velocity it entered with
                        ti.atomic_add(self.outflow_count[k], 1)
            elif ti.static(self.has_inflow) and s.kind[i] == INFLOW:
                if s.x[i][0] >= P.in_x1:
                    s.kind[i] = ti.cast(FLUID, ti.u8)
                    ti.atomic_add(self.inflow_count[self.phase_of(i)], 1)
                v2 = s.v[i].dot(s.v[i])
                if not (ti.abs(v2) < BIG and ti.abs(s.x[i].dot(s.x[i])) < BIG):  # NaN: named, not carried on
                    ti.atomic_min(bad, i)
                ti.atomic_max(vmax2, v2)
            elif ti.static(self.has_outflow) and s.kind[i] == OUTFLOW:
                xi = s.x[i]
                v2 = s.v[i].dot(s.v[i])
                if not (ti.abs(v2) < BIG and ti.abs(xi.dot(xi)) < BIG):  # a NaN would neither leave nor limit dt
                    ti.atomic_min(bad, i)
                gone = xi[0] >= P.out_x1
                for d in ti.static(range(self.dim)):
                    gone = gone or xi[d] < P.lo[d] or xi[d] > P.hi[d]
                if gone:
                    s.kind[i] = ti.cast(REMOVED, ti.u8)
                else:
                    ti.atomic_max(vmax2, v2)
                    if xi[0] < P.out_x0:  # carried back upstream of the plane (a backflow): fluid again
                        s.kind[i] = ti.cast(FLUID, ti.u8)
                        # its first half kick without an acceleration: the momentum walk left it out as an
                        # outflow particle, and the one it kept is from when it left the main region
                        s.a[i] = ti.Vector.zero(self.real, self.dim)
                        ti.atomic_sub(self.outflow_count[self.phase_of(i)], 1)
        hi_lo = split_index(bad)
        return ti.Vector([vmax2, amax2, numax, hi_lo[0], hi_lo[1]])

    @ti.func
    def _inject(self):
        """New inflow particles at the region's upstream end: each lattice row advances by
        u dt per step and gets a particle whenever it has advanced by dx, so the mass flux is
        rho u dx per row (rho U A in all)."""
        s = self.state
        P = self.prm[None]
        ti.loop_config(serialize=self.serial_light)  # rows take their slots in order when serial
        for r in range(self.n_rows):
            c = self.row_cursor[r] + P.dt * self.row_u[r]
            k = self.row_phase[r]
            while c >= P.dx:
                c -= P.dx
                if k >= 0:
                    slot = ti.atomic_add(s.n[None], 1)
                    if slot < self.capacity:
                        s.x[slot] = ti.Vector.zero(self.real, self.dim)
                        s.x[slot][0] = P.in_x0 + 0.5 * P.dx + c
                        s.x[slot][1] = self.row_y[r]
                        s.v[slot] = ti.Vector.zero(self.real, self.dim)
                        s.v[slot][0] = self.row_u[r]
                        s.a[slot] = ti.Vector.zero(self.real, self.dim)
                        s.rho[slot] = self.row_rho[r]
                        # its own pressure, for a frame written now and for what the next step reads before its
                        # equation of state (the slot held a removed particle's)
                        s.p[slot] = self.eos_p(s.rho[slot], self.ph[k].rho0, self.ph[k].B, self.ph[k].gamma, P.p_b)
                        s.phase[slot] = ti.cast(k, ti.u8)
                        s.kind[slot] = ti.cast(INFLOW, ti.u8)
                        s.slip[slot] = ti.cast(0, ti.u8)
                        s.id[slot] = ti.atomic_add(self.next_id[None], 1)
                        if ti.static(self.wall_isolated):
                            s.fluid_share[slot] = 1.0  # not isolated until a momentum walk has summed it
            self.row_cursor[r] = c

    # ------------------------------------------------------------------ air refill
    @ti.func
    def _node_volume(self, j, kind):
        """The volume particle j takes in a node's fill sum: a wall particle's lattice volume, m / rho else."""
        vol = self.prm[None].volume
        if kind != WALL:
            vol = self.ph[self.phase_of(j)].mass / self.state.rho[j]
        return vol

    @ti.func
    def _refill_task(self, i, j, r, acc: ti.template()):
        s = self.state
        kind = s.kind[j]
        if kind != REMOVED:
            r2 = r.dot(r)
            acc.dmin2 = ti.min(acc.dmin2, r2)
            # walls enter only the share of the support filled (air.refill_max_fill)
            if r2 < acc.support2 and (ti.static(self.refill_fill) or kind != WALL):
                w = acc.alpha * self.kernel.f(ti.sqrt(r2) * acc.inv_h)
                if ti.static(self.refill_fill):
                    acc.fill += self._node_volume(j, kind) * w
                if kind != WALL:
                    acc.sw += w
                    acc.sp += s.p[j] * w
                    acc.sv += s.v[j] * w
                    if self.phase_of(j) != self.refill_phase:
                        acc.water += 1

    @ti.func
    def _node_x(self, node):
        q = ti.Vector.zero(self.real, self.dim)
        for d in ti.static(range(self.dim)):
            q[d] = self.node_lo[d] + (ti.cast(node[d], self.real) + 0.5) * self.prm[None].dx
        return q

    @ti.func
    def _open_task(self, i, j, r, acc: ti.template()):
        s = self.state
        kind = s.kind[j]
        if kind == WALL or (kind != REMOVED and self.phase_of(j) != self.refill_phase):
            r2 = r.dot(r)
            if r2 < acc.support2:
                acc.fill += self._node_volume(j, kind) * acc.alpha * self.kernel.f(ti.sqrt(r2) * acc.inv_h)
                acc.heavy += 1

    @ti.kernel
    def _open_classify(self):
        """air.refill_open, first pass: a node with no particle of another phase and no wall within 2h is
        open (2); one whose support those fill less than air.refill_max_fill is a path (1); others block (0)."""
        s = self.state
        P = self.prm[None]
        for node in ti.grouped(ti.ndrange(*self.node_shape)):
            acc = ti.Struct(heavy=0, fill=0.0, support2=P.support2, alpha=P.alpha, inv_h=P.inv_h)
            self.cells.for_each_neighbor(-1, self._node_x(node), s.x, self._open_task, acc)
            st = 0
            if acc.heavy == 0:
                st = 2
            elif acc.fill < ti.static(self.refill_max_fill):
                st = 1
            self.node_state[node] = st

    @ti.kernel
    def _open_spread(self) -> ti.i32:
        """air.refill_open: a path node next to an open one (of the 3^d around it) opens. Repeated until none
        does; the nodes that end open are those connected to open space, whatever the order of the passes."""
        opened = 0
        for node in ti.grouped(ti.ndrange(*self.node_shape)):
            if self.node_state[node] == 1:
                reached = False
                for off in ti.grouped(ti.ndrange(*([(-1, 2)] * self.dim))):
                    nb = node + off
                    inside = True
                    for a in ti.static(range(self.dim)):
                        inside = inside and nb[a] >= 0 and nb[a] < ti.static(self.node_shape[a])
                    if inside:
                        if self.node_state[nb] == 2:
                            reached = True
                if reached:
                    self.node_state[node] = 2
                    opened += 1
        return opened

    def _open_nodes(self) -> None:
        self._open_classify()
        while self._open_spread() > 0:
            pass

    @ti.kernel
    def _refill(self) -> ti.i32:
        """A new air particle on every free node (no particle closer than 0.9 dx) with water in its
        support (and, with air.refill_max_fill, a support filled less than that): velocity and
        pressure are the Shepard averages of its fluid neighbours, density from the air's Tait law.
        One serial pass over the nodes, so slots, ids and the order of the arrays are the same in
        every run."""
        s = self.state
        P = self.prm[None]
        k = ti.static(self.refill_phase)
        added = 0
        full = False
        ti.loop_config(serialize=True)
        for node in ti.grouped(ti.ndrange(*self.node_shape)):
            q = self._node_x(node)
            acc = ti.Struct(dmin2=BIG, water=0, fill=0.0, sw=0.0, sp=0.0, sv=ti.Vector.zero(self.real, self.dim),
                            support2=P.support2, alpha=P.alpha, inv_h=P.inv_h)
            self.cells.for_each_neighbor(-1, q, s.x, self._refill_task, acc)
            free = acc.water > 0 and acc.sw > 0.0 and acc.dmin2 >= (0.9 * P.dx) ** 2
            if ti.static(self.refill_fill):  # only where the support is not full
                free = free and acc.fill < ti.static(self.refill_max_fill)
            if ti.static(self.refill_open):  # and only where it connects to open space
                free = free and self.node_state[node] == 2
            if free and not full:
                slot = s.n[None]
                if slot < self.capacity:
                    s.n[None] = slot + 1
                    s.x[slot] = q
                    s.v[slot] = acc.sv / acc.sw
                    s.a[slot] = ti.Vector.zero(self.real, self.dim)
                    p = acc.sp / acc.sw
                    s.rho[slot] = self.eos_rho(p, self.ph[k].rho0, self.ph[k].B, self.ph[k].inv_gamma, P.p_b)
                    s.p[slot] = p
                    s.drho[slot] = 0.0
                    if ti.static(self.sgs):
                        s.mu_t[slot] = 0.0
                    if ti.static(self.wall_isolated):
                        s.fluid_share[slot] = 1.0  # as for a loaded particle
                    if ti.static(self.verlet):  # no step before: its first is an Euler step
                        s.v_prev[slot] = s.v[slot]
                        s.rho_prev[slot] = -1.0
                    if ti.static(self.lag):  # no walk has summed its damping yet (the slot may hold another's)
                        s.a_d[slot] = ti.Vector.zero(self.real, self.dim)
                        s.a_d_old[slot] = ti.Vector.zero(self.real, self.dim)
                    if ti.static(self.lag_dd):
                        s.drho_d[slot] = 0.0
                        s.drho_d_old[slot] = 0.0
                    s.phase[slot] = ti.cast(k, ti.u8)
                    s.kind[slot] = ti.cast(FLUID, ti.u8)
                    s.slip[slot] = ti.cast(0, ti.u8)
                    s.id[slot] = self.next_id[None]
                    self.next_id[None] += 1
                    added += 1
                else:
                    full = True  # out of room: report and stop
        if full:
            added = -1 - added
        return added

    # ------------------------------------------------------------------ far air
    @ti.kernel
    def _prune(self) -> ti.i32:
        """Delete the air particles with no water in the link cells within prune_cells of their own
        (air.prune_every): mark the cells that hold water, then look around each air particle."""
        s = self.state
        g = self.cells.grid[None]
        k_air = ti.static(self.prune_phase)
        reach = ti.static(self.prune_cells)
        for c in range(g.total):
            self.wet[c] = ti.cast(0, ti.u8)
        for i in range(s.n[None]):
            if s.kind[i] == FLUID and self.phase_of(i) != k_air:
                self.wet[self.cells.flat(self.cells.cell_coord(s.x[i]))] = ti.cast(1, ti.u8)
        removed = 0
        for i in range(s.n[None]):
            if s.kind[i] == FLUID and self.phase_of(i) == k_air:
                ci = self.cells.cell_coord(s.x[i])
                near = False
                for off in ti.grouped(ti.ndrange(*([(-reach, reach + 1)] * self.dim))):
                    cc = ci + off
                    inside = True
                    for a in ti.static(range(self.dim)):
                        if ti.static(self.cells.periodic[a]):
                            cc[a] = cc[a] % g.ncell[a]  # Python's sign rule: never negative
                        else:
                            inside = inside and cc[a] >= 0 and cc[a] < g.ncell[a]
                    if inside and not near:
                        near = self.wet[self.cells.flat(cc)] != 0
                if not near:
                    s.kind[i] = ti.cast(REMOVED, ti.u8)
                    ti.atomic_add(self.removed_why[k_air, WHY_FAR], 1)
                    removed += 1
        return removed

    # ------------------------------------------------------------------ schedule
    @ti.kernel
    def _step(self, dt: float, u_shift: float) -> ti.types.vector(6, ti.f32):
        """One whole step in one launch; each loop in the functions below is a pass of its own
        (the walks parallel, the light passes serial or parallel by runtime.light_passes)."""
        self.prm[None].dt = dt
        self.prm[None].shift_u = u_shift
        self._kick_drift_and_bin()
        self.cells.build(self.state.n)
        self._midpoints()  # before the outlet: halfway along the move an outflow particle made, at its old v
        if ti.static(self.out_extrapolate):
            self._outlet()
        self._continuity()
        self._update_and_walls(1)
        self._momentum()
        out = self._kick(1)
        over = 0
        if ti.static(self.has_inflow):
            self._inject()
            if self.state.n[None] > self.capacity:  # never overwrite: report and stop
                over = self.state.n[None] - self.capacity
                self.state.n[None] = self.capacity
        return ti.Vector([out[0], out[1], out[2], out[3], out[4], ti.cast(over, ti.f32)])

    @ti.kernel
    def _step_verlet(self, dt: float, dt_prev: float, euler: float) -> ti.types.vector(5, ti.f32):
        """One step of numerics.integrator verlet in one launch: advance from the last walk's rates, bin,
        the pressure and the wall condition, then the one walk for the next step's rates."""
        self.prm[None].dt = dt
        self.prm[None].dt_prev = dt_prev
        self.prm[None].euler = euler
        self._verlet_update_and_bin()
        self.cells.build(self.state.n)
        self._update_and_walls(0)
        self._fused_once()
        return self._kick(0)

    @ti.kernel
    def _start(self) -> ti.types.vector(5, ti.f32):
        """Bin the initial state and compute its accelerations (the first kick needs them), and with
        numerics.integrator verlet its density rates too (the first step advances from both)."""
        s = self.state
        ti.loop_config(serialize=self.serial_light)
        for i in range(s.n[None]):
            self.cells.count(i, s.x[i], s.kind[i] != REMOVED)
        self.cells.build(s.n)
        self._update_and_walls(0)
        if ti.static(self.verlet):
            self._fused_once()
        else:
            self._momentum()
        return self._kick(0)

    def nbytes_per_particle(self) -> int:
        """Bytes of field storage per unit of capacity: the particle state's and the sums that the
        pair-once walks keep per particle for the far ends of pairs."""
        return self.state.nbytes_per_particle(extra=(self.wall_frac, self.div_r, self.grad_v))

    def initialise(self):
        self._read_stats(self._start())
        self.dt_prev = 0.0

    def _read_stats(self, st) -> int:
        st = st.to_numpy()
        self.last_stats = {"vmax": math.sqrt(max(float(st[0]), 0.0)), "amax": math.sqrt(max(float(st[1]), 0.0)),
                           "numax": float(st[2])}
        return join_index(st[3], st[4])

    def next_dt(self) -> tuple[float, str]:
        P = self.params
        s = self.last_stats
        lim = dt_limits(P.h, P.c0, s["vmax"], s["amax"], s["numax"], P.cfl, P.cfl_force,
                        P.cfl_viscous * P.viscous_factor)
        # the continuity walk looks up midpoint pairs in the cells of x^{n+1}
        if not self.verlet:  # verlet's walk takes its pairs where they were binned
            lim["skin"] = 0.5 * self.skin / s["vmax"] if s["vmax"] > 0 else math.inf
        name = min(lim, key=lim.get)
        return lim[name], name

    def step(self, dt: float) -> None:
        """Advance by dt; raise Unstable with the bad particle's details if the guard fires."""
        if self.verlet:
            every = self.params.verlet_steps
            # an Euler step where there is no step before (a start, a stage's or after initialise()) and every
            # numerics.verlet_steps. A step that an output time cuts short stays a leapfrog step over the two
            # unequal steps: in the linear analysis of a sound wave at omega dt = 0.6 a cycle with a step cut to
            # a tenth damps it more that way than with Euler steps at the cut (0.9830 against 0.9866 per step
            # over 40 steps, filter 0.05, damping 0.02)
            euler = self.dt_prev == 0.0 or (every is not None and self.steps % every == 0)
            st = self._step_verlet(dt, self.dt_prev, 1.0 if euler else 0.0)
            self.dt_prev = dt
            over = 0  # no inflow with verlet
        else:
            st = self._step(dt, self.last_stats["vmax"])
            over = int(st[5])
        bad = self._read_stats(st)
        self.t += dt
        self.steps += 1
        if bad < NONE - 1000:
            raise Unstable(*self._describe_bad(bad))
        if self.refill and self.steps % self.params.air_refill["every"] == 0:
            if self.refill_open:
                self._open_nodes()
            added = int(self._refill())
            if added < 0:
                raise CapacityExceeded(
                    f"at t = {self.t:.6g} s the air refill needed more particles than the capacity of "
                    f"{self.capacity}; set numerics.capacity larger (now {self.capacity})")
            self.added += added
        if self.prune and self.steps % self.params.air_prune["every"] == 0:
            self._prune()
        if over > 0:
            raise CapacityExceeded(
                f"at t = {self.t:.6g} s the inflow needed {over} particles beyond the capacity of "
                f"{self.capacity}; set numerics.capacity larger (now {self.capacity})")

    def _seam_hint(self, x, outside, lo, hi) -> str:
        """Why a particle just past a periodic seam with a shift may be outside: crossing the max face
        moves it by +shift, crossing the min face by -shift, and a domain without that much room
        beyond the flow at the other face loses it through its side."""
        P = self.params
        for p, shift in P.periodic.items():
            near_min = x[p] - P.domain_lo[p] < P.support
            near_max = P.domain_hi[p] - x[p] < P.support
            for a in outside:
                moved = shift[a] if near_min else -shift[a] if near_max else 0.0
                if (moved > 0 and x[a] > hi[a]) or (moved < 0 and x[a] < lo[a]):
                    side = "domain.max" if moved > 0 else "domain.min"
                    return (f" just after crossing the periodic seam along {'xyz'[p]}, which moves a particle "
                            f"by {moved:+g} m along {'xyz'[a]}: where the flow crosses the seam, the domain needs at "
                            f"least that much room beyond it on that side ({side} along {'xyz'[a]})")
        return ""

    def _describe_bad(self, i: int) -> tuple[str, dict]:
        s = self.state
        P = self.params
        x = s.x[i].to_numpy()
        v = s.v[i].to_numpy()
        rho = float(s.rho[i])
        k = int(s.phase[i])
        pid = int(s.id[i])
        phase = P.phases[k]
        reasons = []
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(v)) and math.isfinite(rho)):
            reasons.append("non-finite value")
        lo = np.array(P.domain_lo) - P.domain_margin
        hi = np.array(P.domain_hi) + P.domain_margin
        outside = [a for a in range(self.dim) if a not in P.periodic and not (lo[a] <= x[a] <= hi[a])]
        if outside:
            reasons.append("left the domain along " + ",".join("xyz"[a] for a in outside)
                           + self._seam_hint(x, outside, lo, hi))
        ratio = rho / phase.rho0
        if not (phase.density_band[0] <= ratio <= phase.density_band[1]):
            reasons.append(f"density ratio rho/rho0 = {ratio:.6g} outside {list(phase.density_band)}")
        if not reasons:
            reasons.append("speed or acceleration overflow")
        info = {"t": self.t, "step": self.steps, "id": pid, "phase": phase.name, "x": x.tolist(),
                "v": v.tolist(), "rho": rho, "reason": "; ".join(reasons)}
        fmt = lambda a: "(" + ", ".join(f"{c:.6g}" for c in a) + ")"  # noqa: E731
        msg = (f"unstable at t = {self.t:.6g} s (step {self.steps}): particle id {pid} ({phase.name}) "
               f"{info['reason']}; x = {fmt(x)} m, v = {fmt(v)} m/s, rho = {rho:.6g} kg/m^3")
        return msg, info

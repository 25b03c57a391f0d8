"""Particle state as Taichi fields: fixed capacity, an active count, and one way out
(``snapshot``) that returns numpy arrays.

Particles 0..n-1 are active. Kinds follow the contract: 0 fluid, 1 wall, 2 inflow,
3 outflow. Particle mass is not stored: it is rho0 dx^d of the particle's phase (the phase
table), which keeps every phase's mass exactly constant by construction.
"""

import math

import numpy as np
import taichi as ti

FLUID, WALL, INFLOW, OUTFLOW = 0, 1, 2, 3
REMOVED = 255  # marked for deletion; the next binning moves it past the active range
KIND_NAMES = {FLUID: "fluid", WALL: "wall", INFLOW: "inflow", OUTFLOW: "outflow"}
NO_SLIP, FREE_SLIP = 0, 1


def capacity_bucket(n: int, minimum: int = 1024) -> int:
    """Round a size up to the next of 1024 * 2^(k/4): few distinct shapes, so compiled
    kernels are shared (through the offline cache) by scenes of similar size, and at most
    19 % of the storage unused."""
    n = max(int(n), minimum)
    k = math.ceil(4.0 * math.log2(n / minimum) - 1e-9)
    size = minimum * 2.0 ** (k / 4.0)
    return int(math.ceil(size / 256.0) * 256)


def _signature(field):
    if isinstance(field, ti.MatrixField):
        return ("matrix" if field.ndim == 2 else "vector", field.n, field.m, field.dtype)
    return ("scalar", field.dtype)


def _twin(field, capacity):
    if isinstance(field, ti.MatrixField):
        if field.ndim == 2:
            return ti.Matrix.field(field.n, field.m, field.dtype, shape=capacity)
        return ti.Vector.field(field.n, field.dtype, shape=capacity)
    return ti.field(field.dtype, shape=capacity)


@ti.data_oriented
class ParticleState:
    """Struct-of-arrays particle fields.

    x, v     position and velocity (for wall particles v holds the mirrored no-slip
             velocity used by the viscous term; walls themselves do not move)
    rho, p   density and pressure
    a, drho  dv/dt and drho/dt of the last evaluation
    v_ghost  for no-slip wall particles: the mirrored velocity the viscous terms see
    phase, kind, slip, id   integer tags
    mu_t     sub-grid viscosity (only with SGS)
    fluid_share  sum_b V_b W_ab over the fluid neighbours and itself (only with wall_separation isolated)
    v_prev, rho_prev  velocity and density of the step before (only with numerics.integrator verlet)
    a_d, a_d_old, drho_d, drho_d_old  the damping rates of this walk and of the walk before (only with
             numerics.verlet_damping lagged; the density's only with the density diffusion)
    rho_w, p_w, v_ghost_k   wall density, pressure and mirror velocity as seen by each phase
             (only with more than one phase)
    """

    def __init__(self, dim: int, capacity: int, real, n_phases: int, *, sgs: bool = False,
                 clearance: bool = False, shifting: bool = False, fluid_share: bool = False,
                 verlet: bool = False, lagged: bool = False, lagged_drho: bool = False,
                 pressure: bool = False):
        self.dim = dim
        self.capacity = capacity
        self.real = real
        self.n_phases = n_phases
        self.sgs = sgs
        self.n = ti.field(ti.i32, shape=())
        vec = lambda: ti.Vector.field(dim, real, shape=capacity)  # noqa: E731
        sca = lambda: ti.field(real, shape=capacity)  # noqa: E731
        self.x, self.v, self.v_ghost, self.a = vec(), vec(), vec(), vec()
        self.rho, self.p, self.drho = sca(), sca(), sca()
        self.phase = ti.field(ti.u8, shape=capacity)
        self.kind = ti.field(ti.u8, shape=capacity)
        self.slip = ti.field(ti.u8, shape=capacity)
        self.id = ti.field(ti.i32, shape=capacity)
        self.mu_t = sca() if sgs else None
        multi = n_phases > 1
        self.rho_w = ti.Vector.field(n_phases, real, shape=capacity) if multi else None
        self.p_w = ti.Vector.field(n_phases, real, shape=capacity) if multi else None
        self.v_ghost_k = ti.Matrix.field(n_phases, dim, real, shape=capacity) if multi else None
        # wall clearance: a wall particle's signed distance to the surface and the outward normal;
        # for a fluid particle, between the momentum walk and the kick, its own estimates of both
        self.wall_sd = sca() if clearance else None
        self.wall_n = vec() if clearance else None
        # particle shifting: grad C, faded out near a free surface, from the momentum walk to the
        # kick of the same step (not reordered: it never outlives a binning)
        self.grad_c = vec() if shifting else None
        # numerics.wall_separation isolated: sum_b V_b W_ab over a fluid particle's fluid neighbours and
        # itself, from the momentum walk to the next step's continuity walk (so it is reordered)
        self.fluid_share = sca() if fluid_share else None
        # numerics.integrator verlet: the velocity and density of the step before (n-1), which the
        # two-step leapfrog advances from; written before the binning, so they are reordered
        self.v_prev = vec() if verlet else None
        self.rho_prev = sca() if verlet else None
        # numerics.verlet_damping lagged: the damping part of the acceleration (and of the density rate, with
        # the density diffusion) that the walk sums apart, from the walk to the next update (not reordered),
        # and the one of the walk before, which the update advances with (written before the binning, so
        # reordered)
        self.a_d = vec() if lagged else None
        self.a_d_old = vec() if lagged else None
        self.drho_d = sca() if lagged_drho else None
        self.drho_d_old = sca() if lagged_drho else None
        # fields that persist across the reorder, each with a scratch twin; the continuity walk
        # runs before the wall pass, so the wall values it reads must move with their particles.
        # The acceleration does not: the first kick reads it before the binning and the momentum
        # walk writes it anew after, for every particle that the next kick moves.
        persistent = [self.x, self.v, self.rho, self.phase, self.kind, self.slip, self.id]
        if pressure:  # read before the equation of state runs anew (wall separation's tension test, the outlet)
            persistent.append(self.p)
        if sgs:
            persistent.append(self.v_ghost)
        if multi:
            persistent += [self.rho_w, self.v_ghost_k] if sgs else [self.rho_w]
        if clearance:
            persistent += [self.wall_sd, self.wall_n]
        if fluid_share:
            persistent.append(self.fluid_share)
        if verlet:
            persistent += [self.v_prev, self.rho_prev]
        if lagged:
            persistent.append(self.a_d_old)
        if lagged_drho:
            persistent.append(self.drho_d_old)
        # one scratch field per field type, shared by every field of that type: the reorder
        # permutes the fields one after another through it
        scratch = {}
        self._reorder = []
        for f in persistent:
            key = _signature(f)
            if key not in scratch:
                scratch[key] = _twin(f, capacity)
            self._reorder.append((f, scratch[key]))
        self._scratch = list(scratch.values())
        # the positions at the middle of the step, x^{n+1/2} = x^{n+1} - dt/2 v_h, for the continuity
        # walk: in the vector scratch twin, which is free from the end of a reorder to the next one
        self.x_mid = scratch[_signature(self.x)]

    def reorder_pairs(self):
        """(field, scratch) pairs that the link cells permute into cell order."""
        return list(self._reorder)

    @property
    def n_active(self) -> int:
        return int(self.n[None])

    def nbytes_per_particle(self, extra=()) -> int:
        """Bytes of field storage per unit of capacity, scratch twins included, and of the per-particle
        fields in ``extra`` (the solver's own)."""
        sizes = {ti.f32: 4, ti.f64: 8, ti.i32: 4, ti.u8: 1}
        fields = [f for f in vars(self).values() if isinstance(f, (ti.Field, ti.MatrixField))]
        fields += self._scratch + [f for f in extra if f is not None]
        total = 0
        counted = set()
        for f in fields:
            if f.shape != (self.capacity,) or id(f) in counted:  # x_mid is a scratch twin, counted once
                continue
            counted.add(id(f))
            comps = f.n * (f.m if isinstance(f, ti.MatrixField) and f.ndim == 2 else 1) \
                if isinstance(f, ti.MatrixField) else 1
            total += comps * sizes[f.dtype]
        return total

    def load(self, arrays: dict[str, np.ndarray]) -> None:
        """Copy a numpy particle set (x, v, rho, phase, kind, slip, id) into fields 0..n-1."""
        n = len(arrays["x"])
        if n > self.capacity:
            raise ValueError(f"{n} particles exceed the capacity {self.capacity}")
        real_np = np.float32 if self.real == ti.f32 else np.float64

        def put(field, data, dtype, shape_tail=()):
            full = np.zeros((self.capacity, *shape_tail), dtype=dtype)
            full[:n] = data
            field.from_numpy(full)

        put(self.x, arrays["x"], real_np, (self.dim,))
        put(self.v, arrays["v"], real_np, (self.dim,))
        put(self.v_ghost, np.zeros((n, self.dim)), real_np, (self.dim,))
        put(self.a, np.zeros((n, self.dim)), real_np, (self.dim,))
        put(self.rho, arrays["rho"], real_np)
        put(self.p, np.zeros(n), real_np)
        put(self.drho, np.zeros(n), real_np)
        put(self.phase, arrays["phase"], np.uint8)
        put(self.kind, arrays["kind"], np.uint8)
        put(self.slip, arrays["slip"], np.uint8)
        put(self.id, arrays["id"], np.int32)
        if self.mu_t is not None:
            put(self.mu_t, np.zeros(n), real_np)
        if self.rho_w is not None:
            put(self.rho_w, np.zeros((n, self.n_phases)), real_np, (self.n_phases,))
            put(self.p_w, np.zeros((n, self.n_phases)), real_np, (self.n_phases,))
            put(self.v_ghost_k, np.zeros((n, self.n_phases, self.dim)), real_np, (self.n_phases, self.dim))
        if self.v_prev is not None:  # the first step is an Euler step, which does not read them
            put(self.v_prev, arrays["v"], real_np, (self.dim,))
            put(self.rho_prev, arrays["rho"], real_np)
        for f in (self.a_d, self.a_d_old):  # the first step is an Euler step, which reads the walk's own
            if f is not None:
                put(f, np.zeros((n, self.dim)), real_np, (self.dim,))
        for f in (self.drho_d, self.drho_d_old):
            if f is not None:
                put(f, np.zeros(n), real_np)
        if self.fluid_share is not None:  # not isolated until a momentum walk has summed it
            put(self.fluid_share, np.ones(n), real_np)
        if self.wall_sd is not None:
            if "wall_sdf" not in arrays:
                raise ValueError("wall clearance is on but the particle set carries no wall surface frame")
            put(self.wall_sd, arrays["wall_sdf"], real_np)
            put(self.wall_n, arrays["wall_normal"], real_np, (self.dim,))
        self.n[None] = n

    def snapshot(self, names=("x", "v", "rho", "p", "phase", "kind", "id")) -> dict[str, np.ndarray]:
        """Numpy copies of the active particles' fields (the only way out of Taichi)."""
        n = self.n_active
        alive = self.kind.to_numpy()[:n] != REMOVED
        out = {}
        for name in names:
            field = getattr(self, name)
            if field is None:
                continue
            out[name] = field.to_numpy()[:n][alive].copy()
        return out

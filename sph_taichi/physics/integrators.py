"""How far each time integrator can step a decaying mode: the viscous step limit per integrator.

The viscous terms of Eq. 9 act on the velocity as a diffusion: a mode of it decays as dv/dt = -sigma v, with
sigma = C nu / h^2 at the largest wavenumber (C is the largest eigenvalue of the SPH viscous operator in units
of nu / h^2). ``numerics.cfl_viscous`` bounds dt by cfl_viscous h^2 / nu, so s = sigma dt = C cfl_viscous.
Each scheme keeps the mode from growing only up to some s*:

- midpoint (kick, drift, kick with the rate at the half-step velocity): v^{n+1} = (1 - s) v^n, so s* = 2;
- verlet, damping centred (the leapfrog v^{n+1} = v^{n-1} - 2 s v^n, y^{n-1} kept through the Robert-Asselin
  filter nu): without the filter its second root lies below -1 at any s > 0; with it the roots of
  z^2 - 2 (nu - s) z - (1 - 2 nu + 2 nu s) = 0 stay in the unit circle up to s* = 2 nu / (1 + nu), 0.095 at
  nu = 0.05;
- verlet, damping lagged (the damping summed by the walk of the step before, a forward step over 2 dt):
  s* = 1 without the filter, 1 - nu to first order with it (0.950 at nu = 0.05);
- an Euler step every numerics.verlet_steps steps between leapfrog steps: the cycle's map, and the leapfrog's
  own limit as well (viscous_step_factor takes the smaller).

The configured cfl_viscous is the midpoint scheme's; the others step at cfl_viscous s* / 2, which keeps the same
margin. Runs of configs/poiseuille.yaml (h/dx 1.5) at effective values c bear this out (scripts/viscous_step.py,
docs/benchmarks.md, section viscous_step): midpoint held at c = 0.16 and grew at 0.17, the centred leapfrog with
the filter 0.05 held at 0.0075 and grew at 0.01, the lagged one held at 0.07 and grew at 0.08. One C in (11.9,
12.5] explains all six.
"""
from __future__ import annotations

import functools

import numpy as np

MIDPOINT_DECAY_LIMIT = 2.0  # s* of the midpoint scheme: v^{n+1} = (1 - s) v^n


def linear_map(step, n: int) -> np.ndarray:
    """The linear map of ``step`` (a function of an n-vector state) as a matrix."""
    return np.array([step(e) for e in np.eye(n)]).T


def decay_map(s: float, integrator: str, damping: str = "centred", nu: float = 0.0,
              euler_every: int | None = None) -> tuple[np.ndarray, int]:
    """The map of one cycle of the scheme applied to dv/dt = -sigma v with s = sigma dt (equal steps), and the
    cycle's number of steps. The verlet state is (v^n, filtered v^{n-1}) and with the lagged damping also the
    damping rate the walk of the step before summed (from the unfiltered v^{n-1} it saw)."""
    if integrator == "midpoint":
        def mid(st):
            v, a = st  # a = dt a^n, from the step before's end
            vh = v + 0.5 * a
            a1 = -s * vh
            return [vh + 0.5 * a1, a1]
        return linear_map(mid, 2), 1
    if integrator != "verlet":
        raise ValueError(f"unknown integrator {integrator!r}")
    lagged = damping == "lagged"

    def leapfrog(st):
        v, vp = st[0], st[1]
        d = st[2] if lagged else s * v
        v1 = vp - 2.0 * d
        out = [v1, v + nu * (v1 - 2.0 * v + vp)]
        return out + [s * v] if lagged else out

    def euler(st):  # no y^{n-1} in it, and none filtered
        v = st[0]
        out = [v - s * v, v]
        return out + [s * v] if lagged else out

    n = 3 if lagged else 2
    L = linear_map(leapfrog, n)
    if euler_every is None:
        return L, 1
    with np.errstate(over="ignore", invalid="ignore"):  # a map that overflows grows: decay_growth says so
        return np.linalg.matrix_power(L, euler_every - 1) @ linear_map(euler, n), euler_every


def decay_growth(s: float, *args, **kw) -> float:
    """The largest growth per step of the decaying mode (the map's spectral radius over a cycle, to 1/steps;
    inf where the cycle's map overflows)."""
    M, steps = decay_map(s, *args, **kw)
    if not np.all(np.isfinite(M)):
        return float("inf")
    return float(np.max(np.abs(np.linalg.eigvals(M)))) ** (1.0 / steps)


@functools.lru_cache(maxsize=64)
def decay_step_limit(integrator: str, damping: str = "centred", nu: float = 0.0,
                     euler_every: int | None = None, tol: float = 1e-9) -> float:
    """s*: the largest s = sigma dt below which the scheme keeps every decaying mode from growing (0 if it
    grows at any step, or already at s = 1e-6). Scanned on a grid of 0.001 up to 2.5, then bisected to a
    millionth of the crossing."""
    args = (integrator, damping, nu, euler_every)
    last = 0.0
    for s in np.arange(0.001, 2.5, 0.001):
        if decay_growth(float(s), *args) > 1.0 + tol:
            lo, hi = last, float(s)
            if lo == 0.0:  # below the grid's first point: at s = 1e-6 or not at all
                if decay_growth(1e-6, *args) > 1.0 + tol:
                    return 0.0
                lo = 1e-6
            while hi - lo > 1e-6 * hi:
                mid = 0.5 * (lo + hi)
                if decay_growth(mid, *args) > 1.0 + tol:
                    hi = mid
                else:
                    lo = mid
            return lo
        last = float(s)
    return last


def viscous_step_factor(integrator: str, damping: str = "centred", nu: float = 0.0,
                        euler_every: int | None = None) -> float:
    """The factor on numerics.cfl_viscous that gives this scheme the midpoint scheme's margin: s* / 2. With Euler
    steps every ``euler_every`` steps the leapfrog between them must keep the mode from growing too: a cycle
    whose Euler step resets a mode that the leapfrog lets grow is bounded, but the mode may grow 40 and 130 times
    within it (the leapfrog's map over up to 40 steps at 0.9 of the cycle's limit, filter 0.05 and 0)."""
    if integrator == "midpoint":
        return 1.0
    s_star = decay_step_limit(integrator, damping, float(nu))
    if euler_every is not None:
        s_star = min(s_star, decay_step_limit(integrator, damping, float(nu), euler_every))
    return s_star / MIDPOINT_DECAY_LIMIT

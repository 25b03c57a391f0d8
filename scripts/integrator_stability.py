"""How the time integrators treat a sound wave: the growth per step of the linear acoustic mode.

    python scripts/integrator_stability.py            # prints the table, writes the docs section
    python scripts/integrator_stability.py --no-doc

A weakly compressible sound wave of one wavenumber obeys drho/dt = -omega v, dv/dt = omega rho (both
scaled), with omega = c0 k_eff, and the artificial viscosity adds a damping zeta omega to dv/dt. Each
scheme maps the state of one step to the next by a matrix; its largest eigenvalue modulus is the growth
per step, 1 for a wave kept exactly, above 1 for one that grows until the run fails. The schemes are
those of numerics.integrator and the one-walk schemes considered beside them:

- midpoint: kick, drift, rho from the rate at the midpoint with the half-step velocity, the momentum
  rate at the end, kick (two walks per step);
- verlet: the two-step leapfrog y^{n+1} = y^{n-1} + 2 dt f(y^n) (one walk), with an Euler step every N
  steps (DualSPHysics' VerletSteps) or with the Robert-Asselin filter nu (numerics.verlet_filter);
- verlet with the lagged damping (numerics.verlet_damping lagged): the pressure and density rates at n, the
  damping at v^{n-1}, as the rate the step before's walk summed (kept one step): a forward step over 2 dt
  for the damping, which damps the odd-even mode instead of letting it grow;
- predictor-corrector with one walk: rho predicted from the last rate, both rates from the predicted
  state, the trapezoid for rho and the kick for v (the rates of the step before stand in for the
  predictor's, which would need a second walk).

Writes the `integrator_stability` section of docs/benchmarks.md.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from sph_taichi.analysis import write_doc_section  # noqa: E402
from sph_taichi.physics.integrators import linear_map  # noqa: E402


def midpoint(y: float, zeta: float) -> np.ndarray:
    # state (rho, v, A = dt a^n)
    def step(s):
        rho, v, A = s
        vh = v + A / 2
        rho1 = rho - y * vh
        A1 = y * rho1 - zeta * y * vh  # the damping acts on the velocity it sees, the half-step one
        return [rho1, vh + A1 / 2, A1]
    return linear_map(step, 3)


def leapfrog_euler(y: float, zeta: float, every: int) -> np.ndarray:
    """Over ``every`` steps (the last an Euler step), as one map; state (rho^n, v^n, rho^{n-1}, v^{n-1})."""
    def lf(s):
        r, v, rp, vp = s
        return [rp - 2 * y * v, vp + 2 * y * (r - zeta * v), r, v]

    def euler(s):
        r, v, _, _ = s
        return [r - y * v, v + y * (r - zeta * v), r, v]
    M = linear_map(euler, 4)
    L = linear_map(lf, 4)
    for _ in range(every - 1):
        M = L @ M
    return M


def leapfrog_filter(y: float, zeta: float, nu: float, lagged: bool = False) -> np.ndarray:
    """State (rho^n, v^n, filtered rho^{n-1}, filtered v^{n-1}, and with ``lagged`` the damping rate
    zeta v^{n-1} that the walk of the step before summed, from the unfiltered v^{n-1} it saw, kept for one
    step: numerics.verlet_damping lagged)."""
    def step(s):
        r, v, rp, vp = s[:4]
        damping = s[4] if lagged else zeta * v
        r1 = rp - 2 * y * v
        v1 = vp + 2 * y * (r - damping)
        out = [r1, v1, r + nu * (r1 - 2 * r + rp), v + nu * (v1 - 2 * v + vp)]
        return out + [zeta * v] if lagged else out
    return linear_map(step, 5 if lagged else 4)


def predictor_corrector(y: float, zeta: float) -> np.ndarray:
    # state (rho, v, D = dt drho^n, A = dt a^n)
    def step(s):
        rho, v, D, A = s
        vh = v + A / 2
        rho_p = rho + D
        A1 = y * rho_p - zeta * y * vh
        D1 = -y * vh
        return [rho + (D + D1) / 2, vh + A1 / 2, D1, A1]
    return linear_map(step, 4)


SCHEMES = [
    ("midpoint (two walks)", lambda y, z: midpoint(y, z), 1),
    ("verlet, no filter, no Euler step", lambda y, z: leapfrog_filter(y, z, 0.0), 1),
    ("verlet, an Euler step every 40", lambda y, z: leapfrog_euler(y, z, 40), 40),
    ("verlet, an Euler step every 10", lambda y, z: leapfrog_euler(y, z, 10), 10),
    ("verlet, filter nu = 0.05", lambda y, z: leapfrog_filter(y, z, 0.05), 1),
    ("verlet, filter nu = 0.1", lambda y, z: leapfrog_filter(y, z, 0.1), 1),
    ("verlet, lagged damping, no filter", lambda y, z: leapfrog_filter(y, z, 0.0, True), 1),
    ("verlet, lagged damping, filter nu = 0.05", lambda y, z: leapfrog_filter(y, z, 0.05, True), 1),
    ("predictor-corrector, one walk", lambda y, z: predictor_corrector(y, z), 1),
]


def growth(make, y: float, zeta: float, steps: int) -> float:
    """The largest growth per step (the spectral radius of a map over ``steps`` steps, to the 1/steps)."""
    return float(np.max(np.abs(np.linalg.eigvals(make(y, zeta)))) ** (1.0 / steps))


def stable_up_to(make, zeta: float, steps: int, tol: float = 1e-9) -> float:
    """The largest omega dt (on a grid of 0.005) below which the growth stays at most 1."""
    last = 0.0
    for y in np.arange(0.005, 3.0, 0.005):
        if growth(make, y, zeta, steps) > 1.0 + tol:
            return last
        last = float(y)
    return last


def table(ys, zetas) -> str:
    head = "| scheme | damping zeta | " + " | ".join(f"omega dt = {y:g}" for y in ys) + " | stable up to omega dt |"
    rows = [head, "|" + "---|" * (len(ys) + 3)]
    for name, make, steps in SCHEMES:
        for zeta in zetas:
            cells = [f"{growth(make, y, zeta, steps):.4f}" for y in ys]
            limit = stable_up_to(make, zeta, steps)
            rows.append(f"| {name} | {zeta:g} | " + " | ".join(cells) + f" | {limit:.3f} |")
    return "\n".join(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--no-doc", action="store_true")
    args = ap.parse_args(argv)
    ys = (0.3, 0.6, 0.8, 0.9, 1.0, 1.5)
    text = f"""## How the integrators treat a sound wave (linear analysis)

Command: `python scripts/integrator_stability.py {' '.join(argv if argv is not None else sys.argv[1:])}`.
The growth per step of a sound wave, drho/dt = -omega v, dv/dt = omega rho - zeta omega v, under each
scheme (the script's docstring defines them): the largest eigenvalue modulus of the map from one step to
the next (over the N steps of a cycle with an Euler step, to the 1/N). 1 keeps the wave, below 1 damps it,
above 1 lets it grow. omega dt = c0 k_eff dt is about the CFL number times h k_eff, where k_eff is the
wavenumber at which the SPH gradient of a wave is largest. "stable up to" is the largest omega dt on a grid
of 0.005 from which on the growth exceeds 1 (0.000: above 1 already at the smallest step).

{table(ys, (0.0, 0.02, 0.1))}
"""
    print(text)
    if not args.no_doc:
        write_doc_section(ROOT / "docs" / "benchmarks.md", "integrator_stability", text, "# Benchmarks\n")
    return 0


if __name__ == "__main__":
    from _common import run_main

    raise SystemExit(run_main(main))

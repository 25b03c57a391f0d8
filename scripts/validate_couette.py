"""Start-up plane Couette flow (configs/couette.yaml: the upper plate slides, its particles stay put)
against the series solution at several resolutions across the channel, and at the config's resolution
with h/dx = 1.3. Writes docs/images/couette_*.png and the couette section of docs/validation.md.

    python scripts/validate_couette.py                       # L/dx = 20, 40, 80 and 40 at h/dx = 1.3
    python scripts/validate_couette.py --quick               # L/dx = 20 only
    python scripts/validate_couette.py --resolutions 20 40 --alt-h-over-dx 1.2
    python scripts/validate_couette.py --two-phase            # configs/couette_two_phase.yaml at L/dx 20, 40, 80

The runs, tables and figures are those of scripts/validate_poiseuille.py, for this flow.
"""
from __future__ import annotations

import math
import sys
import time

import numpy as np

import _common as C
import validate_poiseuille as P
from _common import plt
from sph_taichi.analysis import couette_series, couette_two_layer, row_profile


def _couette_scene(probe, L, nu):
    V0 = C.sliding_speed(probe, "couette.yaml")
    return (V0, f"(the plate at y = 0 at rest, the one at y = L = {L:g} m sliding along x at V0 = {V0:g} m/s from "
                f"t = 0, its particles staying put (`solids.1.velocity`); nu = {nu:g} m^2/s, no body force, periodic "
                f"along x, no artificial viscosity)", "divided by V0")


COUETTE = dict(
    name="couette", config="couette.yaml", table="couette_series_solution_nondim.csv",
    title="Start-up Couette flow (Morris, Fox and Zhu 1997)", series=couette_series, scene=_couette_scene,
    length_keys=("domain.max.0", "solids.0.size.0", "solids.1.size.0", "fluids.0.size.0"), ylabel="v / V0",
    fast_reading=None, doc=__doc__,
    alt_reading="The steady Couette profile, V0 y / L, does not depend on nu: a viscous term weaker than "
                "mu laplacian(v) (the lattice-sum shortfall at h/dx below 1.5 that the config's comment states) "
                "slows only the start.")


TWO_PHASE_LENGTH_KEYS = ("domain.max.0", "solids.0.size.0", "solids.1.size.0", "fluids.0.size.0",
                         "fluids.1.size.0")


def two_phase(argv=None):
    """configs/couette_two_phase.yaml (water under air, 1000:1) at several resolutions against the steady
    two-layer profile (analysis.couette_two_layer): the section couette_two_phase."""
    ap = C.parser("Two-phase Couette flow (water under air at 1000:1) against its steady two-layer profile.")
    ap.add_argument("--two-phase", action="store_true", help="this case (the default is the start-up flow)")
    from _common import positive
    ap.add_argument("--resolutions", type=positive(int), nargs="+", default=[20, 40, 80],
                    help="particles across the channel, L/dx (default: 20 40 80)")
    args = ap.parse_args(argv)
    started = time.perf_counter()
    config = "couette_two_phase.yaml"
    probe = C.load_scene(C.CONFIGS / config)
    L = probe.domain.max[1] - probe.domain.min[1]
    V0 = C.sliding_speed(probe, config)
    water, air = probe.fluids
    depth = water.size[1]
    mu_w, mu_a = (next(p.mu for p in probe.phases if p.name == b.phase) for b in (water, air))
    rho_w, rho_a = (next(p.rho0 for p in probe.phases if p.name == b.phase) for b in (water, air))
    u_top = float(couette_two_layer(depth, depth, mu_w, mu_a, L, V0))
    rows, runs = [], []
    for n in args.resolutions:
        dx = L / n
        length = P.CELLS_ALONG_X * dx
        last = {}

        def observe(sim, snap):
            fluid = snap["kind"] == 0
            last["profile"] = row_profile(snap["x"][fluid, 1].astype(np.float64),
                                          snap["v"][fluid, 0].astype(np.float64), sim.params.dx)

        overrides = [f"numerics.dx={dx!r}", *P.length_overrides(TWO_PHASE_LENGTH_KEYS, probe.domain.min[0], length),
                     *C.runtime_overrides(args)]
        C.log(args, f"L/dx = {n} ...")
        summary, _ = C.run(config, overrides, observe)
        y, u = last["profile"]
        exact = couette_two_layer(y, depth, mu_w, mu_a, L, V0)
        err = np.abs(u - exact)
        in_water = y < depth
        slope_a = np.polyfit(y[~in_water][1:-1], u[~in_water][1:-1], 1)[0] if (~in_water).sum() > 3 else math.nan
        tau = mu_a * slope_a
        tau_exact = V0 / (depth / mu_w + (L - depth) / mu_a)
        runs.append((n, y, u, exact, float(err.max() / V0)))
        rows.append([str(n), *C.run_columns(summary), f"{100 * err.max() / V0:.2f} %",
                     f"{y[err.argmax()] * 1e3:.3f}", f"{100 * err[in_water].max() / u_top:.1f} %",
                     f"{100 * (tau / tau_exact - 1):+.2f} %", summary["status"]])
        C.log(args, f"  {summary['status']}: largest error {err.max() / V0:.4f} V0")
    headers = ["L/dx", *C.RUN_HEADERS, "largest error / V0", "at y [mm]", "water: largest error / its top speed",
               "stress in the air (slope of its inner rows) against tau", "status"]
    table = C.markdown_table(headers, rows)
    fig, ax = plt.subplots(figsize=(6, 4.4))
    for k, (n, y, u, exact, _) in enumerate(runs):
        ax.plot(u / V0, y / L, "o", ms=3, mfc="none", color=f"C{k}", label=f"SPH, L/dx = {n}")
    yy = np.linspace(0.0, L, 201)
    ax.plot(couette_two_layer(yy, depth, mu_w, mu_a, L, V0) / V0, yy / L, "k-", lw=1, label="steady solution")
    ax.axhline(depth / L, color="0.6", lw=0.8, ls="--")
    ax.set_xlabel("v / V0")
    ax.set_ylabel("y / L")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    link = C.save_figure(fig, args, "couette_two_phase_profiles.png")
    t_end = probe.numerics.t_end
    text = C.header("Two-phase Couette flow at 1000:1 (steady two-layer profile)", started) + f"""
Scene `configs/{config}`: water ({rho_w:g} kg/m^3, mu = {mu_w:g} Pa s) {depth * 1e3:g} mm deep under air ({rho_a:g}
kg/m^3, mu = {mu_a:g} Pa s) to L = {L * 1e3:g} mm, the upper plate sliding at V0 = {V0:g} m/s from rest, periodic
along x (the channel {P.CELLS_ALONG_X} dx long), to t = {t_end:g} s. The steady state has one shear stress,
tau = V0 / (h_w / mu_w + h_a / mu_a) = {tau_exact:.4g} Pa, and a velocity linear in each layer
(`analysis.couette_two_layer`): the water's top moves at {u_top / V0:.4f} V0. The row-averaged x velocity of the
last frame (`analysis.row_profile`) against it; the stress in the air is mu_a times the slope of a line fitted to
its rows without the first and last.

{table}

![Profiles]({link})
"""
    orders = [math.log(c[4] / f[4]) / math.log(f[0] / c[0]) for c, f in zip(runs, runs[1:])]
    if orders:
        steps = ", ".join(f"{c[0]} -> {f[0]}" for c, f in zip(runs, runs[1:]))
        text += (f"\nThe largest error, at the interface (in the first rows of air), falls at observed orders "
                 f"{C.listing(orders, '.2f')} (L/dx {steps}).\n")
    C.publish(args, "couette_two_phase", text, table)


if __name__ == "__main__":
    from _common import run_main

    raise SystemExit(run_main(two_phase if "--two-phase" in sys.argv[1:] else lambda: P.main(flow=COUETTE)))

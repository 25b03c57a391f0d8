"""The viscous step limit of each integrator: the linear analysis beside runs of configs/poiseuille.yaml.

    python scripts/viscous_step.py              # the table of limits and the runs; writes the docs section
    python scripts/viscous_step.py --quick      # two runs per scheme, to t = 0.05 s
    python scripts/viscous_step.py --no-doc

A viscous mode decays as dv/dt = -sigma v; sph_taichi/physics/integrators.py gives each scheme's s*, the largest
sigma dt it keeps from growing. With dt = c h^2 / nu (c the effective cfl_viscous, the configured one times the
integrator's factor s* / 2) the fastest mode has sigma dt = C c, where C is the largest eigenvalue of the SPH
viscous operator in units of nu / h^2. Each scheme runs the Poiseuille start-up at several c given directly (the
config value is c over the factor, so the factor is taken back out): the largest c that runs and the smallest that
fails bound C between s* / c_fail and s* / c_run. If the analysis is right, the three schemes' bounds overlap.

Writes the `viscous_step` section of docs/benchmarks.md.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

import _common as C
from sph_taichi.analysis import poiseuille_series, row_profile
from sph_taichi.params import derive
from sph_taichi.physics.integrators import decay_step_limit, viscous_step_factor

FILTER = 0.05  # numerics.verlet_filter's default, which the verlet runs keep
# (label, integrator, damping, the effective cfl_viscous values to run)
SCHEMES = [
    ("midpoint", "midpoint", "centred", (0.125, 0.16, 0.17, 0.18, 0.2)),
    ("verlet, centred, filter 0.05", "verlet", "centred", (0.0025, 0.005, 0.0075, 0.01)),
    ("verlet, lagged, filter 0.05", "verlet", "lagged", (0.05, 0.0625, 0.07, 0.08)),
]
# a run holds if it reaches t_end with the profile within this of the series (those that held gave 0.07 to 0.08 %
# at t = 0.2 s): a grown mode need not trip the guard, since the speed it gains shortens the step through the
# other limits until it stops growing, and leaves a profile 10 % off instead
HELD = 0.002
QUICK = {"midpoint": (0.125, 0.16), "verlet, centred, filter 0.05": (0.005, 0.01),
         "verlet, lagged, filter 0.05": (0.0625, 0.08)}


def run_one(integrator: str, damping: str, c_eff: float, t_end: float, threads):
    factor = viscous_step_factor(integrator, damping, FILTER)
    overrides = [] if integrator == "midpoint" else ["numerics.integrator=verlet",
                                                      f"numerics.verlet_damping={damping}"]
    L, nu, F = 1e-3, 1e-6, 2e-4
    vref = F * L * L / (8 * nu)
    last = {}

    def observe(sim, snap):
        fluid = snap["kind"] == 0
        last["profile"] = row_profile(snap["x"][fluid, 1], snap["v"][fluid, 0] / vref, sim.params.dx)
        last["t"] = sim.t

    extra = [f"runtime.threads={threads}"] if threads else []
    summary, sim = C.run("poiseuille.yaml", [*overrides, f"numerics.cfl_viscous={c_eff / factor!r}",
                                             f"numerics.t_end={t_end}", f"output.interval={t_end / 4}", *extra],
                         observe)
    err = float("nan")
    if summary["status"] == "ok":
        y, u = last["profile"]
        err = float(np.abs(u - poiseuille_series(y / L, nu * last["t"] / L**2)).max())
    held = summary["status"] == "ok" and err < HELD
    return {"c": c_eff, "config_cfl_viscous": c_eff / factor, "status": summary["status"], "t": summary["t"],
            "steps": summary["steps"], "viscous_steps": summary["dt_limit_counts"]["viscous"], "error": err,
            "factor": factor, "held": held}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="two runs per scheme, to t = 0.05 s")
    ap.add_argument("--t-end", type=float, default=None, help="simulated time of each run (default 0.2 s, quick 0.05)")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--no-doc", action="store_true")
    from _common import out_folder
    ap.add_argument("--out", type=out_folder, default=C.ROOT / "docs", help="folder of benchmarks.md (default docs/)")
    args = ap.parse_args(argv)
    started = time.perf_counter()
    t_end = args.t_end or (0.05 if args.quick else 0.2)
    results, rows, bounds = [], [], []
    for label, integrator, damping, values in SCHEMES:
        s_star = decay_step_limit(integrator, damping, FILTER)
        runs = [run_one(integrator, damping, c, t_end, args.threads)
                for c in (QUICK[label] if args.quick else values)]
        ok = [r["c"] for r in runs if r["held"]]
        bad = [r["c"] for r in runs if not r["held"]]
        lo = s_star / min(bad) if bad else 0.0
        hi = s_star / max(ok) if ok else float("inf")
        bounds.append((lo, hi))
        for r in runs:
            r.update(scheme=label, s_star=s_star)
            results.append(r)
            err = f"{100 * r['error']:.2f} %" if r["status"] == "ok" else "-"
            if r["held"]:
                end = "held"
            elif r["status"] == "ok":
                end = "grew (to t_end, the profile off)"
            else:
                end = f"grew ({r['status']} at t = {r['t']:.4g} s)"
            rows.append([label, f"{s_star:.4f}", f"{r['factor']:.4f}", f"{r['c']:g}", f"{r['config_cfl_viscous']:.4g}",
                         end, f"{r['steps']:,} ({r['viscous_steps']:,})", err])
        print(f"{label}: s* = {s_star:.4f}, C in ({lo:.2f}, {hi:.2f}]", flush=True)
    lo, hi = max(b[0] for b in bounds), min(b[1] for b in bounds)
    dam = derive(C.load_scene(C.CONFIGS / "dam_break.yaml", ["numerics.integrator=verlet"]))
    table = C.markdown_table(["scheme", "s*", "factor s*/2", "effective cfl_viscous c", "config cfl_viscous",
                              "outcome", "steps (at the viscous limit)",
                              "largest error of the profile (of F L^2 / 8 nu)"], rows)
    per = "; ".join(f"{label}: ({b[0]:.2f}, {b[1]:.2f}]" for (label, *_), b in zip(SCHEMES, bounds))
    verdict = (f"The three bounds overlap in ({lo:.2f}, {hi:.2f}], so one C explains every run and the analysis's "
               f"ratios between the schemes hold. The default cfl_viscous 0.125 is then {0.125 * lo / 2:.2f} to "
               f"{0.125 * hi / 2:.2f} of the midpoint scheme's limit, and the factor gives verlet the same margin."
               if lo < hi else
               f"The bounds do not overlap (largest lower {lo:.2f}, smallest upper {hi:.2f}): the analysis misses "
               f"something in at least one scheme.")
    text = f"""## The viscous step limit of each integrator (numerics.cfl_viscous)

Command: `{C.command()}` ({time.strftime('%Y-%m-%d')}, {(time.perf_counter() - started) / 60:.1f} min;
{C.machine()}).

A viscous mode decays as dv/dt = -sigma v. `sph_taichi/physics/integrators.py` gives each scheme's s*, the
largest sigma dt it keeps from growing: 2 for midpoint, 2 nu / (1 + nu) for the leapfrog with the
Robert-Asselin filter nu (0 without it), about 1 - nu with the lagged damping. numerics.cfl_viscous is the
midpoint scheme's; verlet steps at cfl_viscous s* / 2 (the factor), which keeps the same margin. Here
configs/poiseuille.yaml runs to t = {t_end:g} s at effective values c = cfl_viscous x factor given directly,
so the fastest mode has sigma dt = C c (C: the largest eigenvalue of the SPH viscous operator in units of
nu / h^2, at h/dx 1.5 with the cubic spline). A run holds if it reaches t_end with its profile within
{100 * HELD:g} % of the series: a grown mode need not trip the guard, since the speed it gains shortens the step
through the other limits (the steps not at the viscous limit) until it stops growing, leaving a profile that is
10 % off. A run that holds at c and one that does not at c' bound C to (s* / c', s* / c].

{table}

Bounds on C: {per}. {verdict}
Before the factor the verlet runs of this config, and of configs/couette.yaml with the lagged damping (step
462), failed at the default cfl_viscous 0.125 with either damping; the shipped configs run midpoint, where
nothing changes. In the dam break the viscous limit is {dam.dt_viscous / dam.dt_acoustic:.0f} times the acoustic one
even with the centred factor {dam.viscous_factor:.3f}, so its steps do not change either.
"""
    print(text)
    if not args.no_doc:
        C.save_benchmark(args.out, "viscous_step", C.short_machine(), results, text)
    return 0


if __name__ == "__main__":
    from _common import run_main

    raise SystemExit(run_main(main))

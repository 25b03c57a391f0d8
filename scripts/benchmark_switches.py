"""What each optional term costs: the dam break's throughput with one switch on at a time,
against the shipped scene, side by side in one run.

    python scripts/benchmark_switches.py                 # ~14k particles, 15 blocks of 25 steps per variant
    python scripts/benchmark_switches.py --dx 0.004 --steps 10 --rounds 3

Every optional term is a compile-time switch: off, its code and fields are not compiled in,
so a scene that does not use it runs the shipped kernel. The "shipped (again)" row is a second
simulation of the shipped scene, to show the noise that a "zero cost" is measured against. All
f32 variants are built in one process (each its own kernels and fields), then take turns, one
block of steps each, so that a drift of the machine's speed (on this machine the same process
ran anywhere between 1.2 and 2.7 M particle-steps/s from one start to the next) falls on all of
them alike; a variant's rate is the median of its blocks. f64 needs its own process and is
compared across processes. The fluid is jittered off its lattice first (--jitter, in dx), as in
a developed flow, where the neighbour tests no longer follow a pattern the processor predicts
(see scripts/profile_step.py); the variants then evolve differently (no artificial viscosity
leaves the jitter's noise undamped, for one), and how disordered the particles are changes the
cost of a step, so a row is the cost of the switch in that evolving flow, not of its
arithmetic alone. Writes the `switches` section of docs/benchmarks.md and
docs/benchmark_switches.json. Run it on an idle machine: the numbers are wall-clock.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from _common import child_result, load_average, save_benchmark, short_machine  # noqa: E402

PROBE = "probes=[{name: line, line: [[0.3, 0.005], [0.3, 0.2]], n: [40], every: 1}]"
VARIANTS = [
    ("shipped", "configs/dam_break.yaml as shipped (artificial viscosity 0.02, no SGS, one phase, each pair once "
     "in both walks)", []),
    ("shipped (again)", "the same scene, a second simulation: the noise level", []),
    ("walks gathering", "runtime.pair_walk=gather (both walks gather: every pair evaluated from both ends, as "
     "before 2026-12-15 in the momentum walk and before 2026-12-17 in the continuity walk)",
     ["runtime.pair_walk=gather"]),
    ("no artificial viscosity", "numerics.artificial_viscosity=0 (the term compiled out)",
     ["numerics.artificial_viscosity=0"]),
    ("SGS on", "Smagorinsky sub-grid viscosity (numerics.sgs.enabled=true; its velocity gradient from both ends "
     "of a pair in the continuity walk)", ["numerics.sgs.enabled=true"]),
    ("density diffusion", "delta-SPH, numerics.density_diffusion=0.1 (one flux per pair in the continuity walk)",
     ["numerics.density_diffusion=0.1"]),
    ("second phase (unused)", "an air phase in the table, no air particle: two-phase walls and lookups compiled in",
     ["phases.1={name: air, rho0: 1.0, mu: 1.8e-5}"]),
    ("probe line, every step", "40 probe points sampled every step", [PROBE]),
    ("wall clearance", "numerics.wall_clearance=0.25 (surface frame per wall particle, contact test per fluid "
     "particle; the nearest surface merged from both ends of a pair)",
     ["numerics.wall_clearance=0.25"]),
    ("wall force", "numerics.wall_repulsion=0.5 (Monaghan's short-range force)", ["numerics.wall_repulsion=0.5"]),
    ("particle shifting", "numerics.shifting=6 (concentration gradient in the momentum walk, shift after the kick; "
     "its sums from both ends of a pair)",
     ["numerics.shifting=6"]),
    ("wall separation free", "numerics.wall_separation=free (a test per wall pair in the continuity walk)",
     ["numerics.wall_separation=free"]),
    ("wall separation isolated", "numerics.wall_separation=isolated (as free, and the fluid share of the support "
     "summed in the momentum walk, from both ends of a pair)", ["numerics.wall_separation=isolated"]),
    ("f64", "numerics.precision=f64", ["numerics.precision=f64"]),
    ("link cells 2h + 0.1h, 3x3", "numerics.link_cell_reach=1, link_cell_skin=0.1 (the cells before 2026-12-13)",
     ["numerics.link_cell_reach=1", "numerics.link_cell_skin=0.1"]),
    ("link cells h + 0.15h, 5x5", "numerics.link_cell_reach=2 (cells half as wide, the 5x5 cells around walked; "
     "both walks each pair once, every third strip in a pass)",
     ["numerics.link_cell_reach=2"]),
]


def one(dx: float, variants: list[list[str]], steps: int, rounds: int, jitter: float) -> list[dict]:
    """Runs inside a child process: every variant's simulation is built (and compiled) first, then
    the variants take turns, one block of ``steps`` steps each per round, so that a drift of the
    machine's speed falls on all of them alike."""
    import numpy as np

    import sph_taichi  # noqa: F401
    from _common import jitter_fluid
    from sph_taichi.config import load_scene
    from sph_taichi.simulation import Simulation

    runs = []
    for extra in variants:
        scene = load_scene(ROOT / "configs" / "dam_break.yaml", [f"numerics.dx={dx}", "output.frames=false", *extra])
        t0 = time.perf_counter()
        sim = Simulation(scene)
        setup = time.perf_counter() - t0
        if jitter > 0:
            jitter_fluid(sim.solver, jitter)
        probes = sim.probes if sim.probes is not None and sim.probes.probes else None
        runs.append({"sim": sim, "probes": probes, "setup_s": setup, "rates": []})

    def advance(run):
        solver = run["sim"].solver
        dt, _ = solver.next_dt()
        solver.step(dt)
        if run["probes"] is not None:
            run["probes"].after_step(run["sim"])

    for run in runs:
        for _ in range(10):
            advance(run)
    for _ in range(rounds):
        for run in runs:
            n = run["sim"].solver.state.n_active
            t1 = time.perf_counter()
            for _ in range(steps):
                advance(run)
            run["rates"].append(n * steps / (time.perf_counter() - t1))
    return [{"particles": run["sim"].solver.state.n_active, "setup_s": run["setup_s"], "rates": run["rates"],
             "rate_median": float(np.median(run["rates"])),
             "field_bytes_per_particle": run["sim"].solver.nbytes_per_particle()} for run in runs]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dx", type=float, default=0.002, help="particle spacing (default 0.002: ~14k particles)")
    ap.add_argument("--steps", type=int, default=25, help="steps per timed block")
    ap.add_argument("--rounds", type=int, default=15, help="timed blocks per variant, the variants taking turns")
    ap.add_argument("--jitter", type=float, default=0.25, help="random offset of the fluid, in dx (0: lattice)")
    from _common import out_folder
    ap.add_argument("--out", type=out_folder, default=ROOT / "docs", help="folder of benchmarks.md and the JSON")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child is not None:
        variants = json.loads(args.child)
        print("RESULT " + json.dumps(one(args.dx, variants, args.steps, args.rounds, args.jitter)))
        return 0
    started = time.time()
    results = [{"name": name, "what": what, "overrides": extra} for name, what, extra in VARIANTS]
    # one process per precision (Taichi's default float type is set once per process)
    groups: dict[str, list[dict]] = {}
    for r in results:
        groups.setdefault("f64" if "numerics.precision=f64" in r["overrides"] else "f32", []).append(r)
    for prec, members in groups.items():
        cmd = [sys.executable, __file__, "--child", json.dumps([r["overrides"] for r in members]), "--dx", str(args.dx),
               "--steps", str(args.steps), "--rounds", str(args.rounds), "--jitter", str(args.jitter)]
        got_all, stderr = child_result(cmd)
        if got_all is None:
            print(f"{prec} variants: failed\n{stderr[-2000:]}", file=sys.stderr)
            for r in members:
                r["error"] = stderr[-300:]
            continue
        for r, got in zip(members, got_all):
            r.update(got, process=prec)
            print(f"{r['name']:28s} {r['rate_median'] / 1e6:6.2f} M particle-steps/s ({r['particles']} particles, "
                  f"{r['field_bytes_per_particle']} B/particle)", flush=True)
    results = [({k: v for k, v in r.items() if k != "rate_median"} if "error" in r else r) for r in results]
    base = [r["rate_median"] for r in results if r["name"].startswith("shipped") and "rate_median" in r]
    ref = base[0] if base else float("nan")
    noise = abs(base[1] / base[0] - 1.0) if len(base) > 1 else float("nan")
    rows = ["| variant | what | particle-steps/s | time per step vs shipped | field bytes/particle |",
            "|---|---|---|---|---|"]
    for r in results:
        if "rate_median" not in r:
            rows.append(f"| {r['name']} | {r['what']} | failed | - | - |")
            continue
        rel = ref / r["rate_median"] - 1.0
        rows.append(f"| {r['name']} | {r['what']} | {r['rate_median'] / 1e6:.2f} M | {100 * rel:+.1f} % | "
                    f"{r['field_bytes_per_particle']} B |")
    machine, load = short_machine(), load_average()
    text = f"""## What each switch costs (dam break, one switch at a time)

Command: `python scripts/benchmark_switches.py {' '.join(argv if argv is not None else sys.argv[1:])}`
({time.strftime('%Y-%m-%d')}, {machine}, load average {load:.1f} at the end, {time.time() - started:.0f} s
in all). `configs/dam_break.yaml` at dx = {args.dx:g} m, the fluid jittered by up to {args.jitter:g} dx,
median of {args.rounds} blocks of {args.steps} steps after 10 warm-up steps, the variants taking turns
block by block in one process (f64 in a second one), f32 unless stated, all cores; particle-steps
count every particle, walls included. "Time per step vs shipped" is the extra cost of the variant; the two
"shipped" rows differ only by run-to-run noise ({100 * noise:.1f} % here), which is the resolution of
a "zero cost when off": a switch that is off compiles the shipped kernel itself.

{chr(10).join(rows)}
"""
    save_benchmark(args.out, "switches", machine, results, text)
    return 0


if __name__ == "__main__":
    from _common import run_main

    raise SystemExit(run_main(main))

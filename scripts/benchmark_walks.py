"""Each neighbour walk of a step in a kernel of its own, timed by the wall clock on one and on two
threads: what a walk costs, how much of it is the candidate loop, and what the second core gives.

    python scripts/benchmark_walks.py                     # ~68k particles (dx = 0.84 mm), 3 rounds
    python scripts/benchmark_walks.py --dx 0.002 --rounds 2 --no-doc
    python scripts/benchmark_walks.py --config dam_break_obstacle_two_phase.yaml --dx 0.0012 \\
        --section walks_two_phase
    python scripts/benchmark_walks.py --set numerics.sgs.enabled=true --section walks_sgs

The default dam break (or --config, with --set overrides) at --dx, every fluid particle jittered by
up to 0.25 dx (the state of a developed flow) and advanced a few steps. Then each walk runs alone in
a kernel, 25 calls, median: the continuity walk (over the midpoint positions, made once beforehand)
gathering and each pair once, the wall pass (equation of state and the wall extrapolation), the
momentum walk each pair once and gathering, and "candidates only", the
continuity walk's loop over the cells with its distance test but a pair term that only counts
(what the walk costs beside the pair arithmetic). Each thread count runs in its own process, and
the processes take turns for --rounds rounds. The kernel profiler is off: it times a step's tasks
itself, which changes what they cost. Prints a table; writes it and the JSON into docs/ (section and
file named by --section).
"""

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

from _common import check_scene  # noqa: E402

WALKS = ("continuity, gathering", "continuity, each pair once", "candidates only", "walls", "momentum, each pair once", "momentum, gathering")


def child(dx: float, threads: int, calls: int, config: str, sets: list[str]) -> dict:
    import taichi as ti

    from _common import jitter_fluid
    from sph_taichi.config import load_scene
    from sph_taichi.simulation import Simulation
    from sph_taichi.state import FLUID

    sims = {}
    for walk in ("once", "gather"):
        scene = load_scene(ROOT / "configs" / config,
                           [f"numerics.dx={dx}", f"runtime.threads={threads}", "numerics.t_end=10",
                            "output.interval=10", f"runtime.pair_walk={walk}", *sets], check_geometry=False)
        sim = Simulation(scene)
        jitter_fluid(sim.solver, 0.25)
        for _ in range(3):
            dt, _ = sim.solver.next_dt()
            sim.solver.step(dt)
        sims[walk] = sim.solver
    s, g = sims["once"], sims["gather"]
    st = s.state

    @ti.func
    def count_task(i, j, r, acc: ti.template()):
        r2 = r.dot(r)
        if r2 < acc.support2 and r2 > 0.0:
            acc.drho += 1.0

    @ti.kernel
    def midpoints():
        s._midpoints()

    @ti.kernel
    def continuity():
        s._continuity_gather()

    @ti.kernel
    def candidates():
        for i in range(st.n[None]):
            if st.kind[i] == FLUID:
                acc = s._own(i)
                s.cells.for_each_neighbor(i, st.x_mid[i], st.x_mid, count_task, acc)
                st.drho[i] = acc.drho

    assert s.continuity_once, f"{config}: the continuity walk goes each pair once on the CPU"

    @ti.kernel
    def continuity_once():
        s._continuity_once()

    @ti.kernel
    def walls():
        s._update_and_walls(0)

    @ti.kernel
    def momentum_once():
        s._momentum()

    @ti.kernel
    def momentum_gather():
        g._momentum()

    midpoints()  # the walks move nothing, so these stay the midpoints of every call

    def timed(f):
        f()
        ti.sync()
        out = []
        for _ in range(calls):
            t0 = time.perf_counter()
            f()
            ti.sync()
            out.append(time.perf_counter() - t0)
        return statistics.median(out) * 1e3

    import numpy as np

    def rel_diff(got, want):
        """Largest difference over the largest value, within each phase (the air's drho and mu_t are far
        below the water's), the worst phase."""
        fluid = st.kind.to_numpy() == FLUID
        phase = st.phase.to_numpy() if s.n_phases > 1 else np.zeros(len(fluid), int)
        worst = 0.0
        for k in range(s.n_phases):
            sel = fluid & (phase == k)
            if sel.any() and np.abs(want[sel]).max() > 0:
                worst = max(worst, float(np.abs(got - want)[sel].max() / np.abs(want[sel]).max()))
        return worst

    continuity()
    want = st.drho.to_numpy()
    want_mu = st.mu_t.to_numpy() if s.sgs else None
    continuity_once()
    diff = rel_diff(st.drho.to_numpy(), want)
    if s.sgs:
        diff = max(diff, rel_diff(st.mu_t.to_numpy(), want_mu))
    ms = dict(zip(WALKS, (timed(continuity), timed(continuity_once), timed(candidates), timed(walls),
                          timed(momentum_once), timed(momentum_gather))))
    return {"threads": threads, "particles": int(st.n[None]), "ms": ms, "once_max_rel_diff": diff}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    from _common import positive
    ap.add_argument("--dx", type=positive(float), default=0.00084)
    ap.add_argument("--rounds", type=positive(int), default=3)
    ap.add_argument("--calls", type=positive(int), default=25)
    ap.add_argument("--config", default="dam_break.yaml", help="a shipped config (configs/)")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                    help="config override (repeatable)")
    ap.add_argument("--section", default="walks", help="docs/benchmarks.md section and docs/benchmark_SECTION.json")
    ap.add_argument("--no-doc", action="store_true")
    ap.add_argument("--child", type=int, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if any(s.split("=", 1)[0].strip() == "runtime.pair_walk" for s in args.sets):
        ap.error("--set runtime.pair_walk: the script sets it itself (the once and the gather simulation)")
    if args.child:
        print("RESULT " + json.dumps(child(args.dx, args.child, args.calls, args.config, args.sets)))
        return 0
    check_scene(ROOT / "configs" / args.config, args.sets)
    runs = {1: [], 2: []}
    for _ in range(args.rounds):
        for threads in (1, 2):
            proc = subprocess.run([sys.executable, __file__, "--child", str(threads), "--dx", str(args.dx),
                                   "--calls", str(args.calls), "--config", args.config,
                                   *[f"--set={s}" for s in args.sets]], capture_output=True, text=True, cwd=ROOT)
            line = [x for x in proc.stdout.splitlines() if x.startswith("RESULT ")]
            if not line:
                raise SystemExit(f"the child on {threads} thread(s) failed:\n{proc.stderr[-3000:]}")
            r = json.loads(line[0][7:])
            runs[threads].append(r)
            print(f"{threads} thread(s): " + ", ".join(f"{k} {v:.2f} ms" for k, v in r["ms"].items())
                  + f"; pair-once sums within {r['once_max_rel_diff']:.1e} of the walk's", flush=True)
    n = runs[1][0]["particles"]
    med = {t: {w: statistics.median(r["ms"][w] for r in runs[t]) for w in WALKS} for t in runs}
    lines = ["| walk | 1 thread, each round [ms] | 2 threads, each round [ms] | median 1 / 2 threads [ms] "
             "| speed-up |", "|---|---|---|---|---|"]
    for w in WALKS:
        one = " / ".join(f"{r['ms'][w]:.2f}" for r in runs[1])
        two = " / ".join(f"{r['ms'][w]:.2f}" for r in runs[2])
        lines.append(f"| {w} | {one} | {two} | {med[1][w]:.2f} / {med[2][w]:.2f} | {med[1][w] / med[2][w]:.2f} |")
    machine = f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"
    command = "python scripts/benchmark_walks.py " + " ".join(argv if argv is not None else sys.argv[1:])
    text = ("## The walks one at a time, on one and two threads\n\n"
            f"Command: `{command.strip()}` ({time.strftime('%Y-%m-%d %H:%M')}, {machine}; configs/{args.config}"
            f"{''.join(f' with {s}' for s in args.sets)} at "
            f"dx = {args.dx:g} m, {n:,} particles, f32, jittered by up to 0.25 dx; each walk alone in a kernel, "
            f"median of {args.calls} calls; the two thread counts in their own processes, taking turns, "
            f"{args.rounds} rounds). \"Candidates only\" is the gathering continuity walk with a pair term that only counts. "
            "The pair-once continuity walk (the one the scene runs on the CPU) finds each pair once in the strips "
            "and colours of the pair-once momentum walk and adds its terms to both ends; its drho (and mu_t, with "
            f"SGS) is within {max(r['once_max_rel_diff'] for t in runs for r in runs[t]):.1e} of the gathering "
            "walk's (largest difference over the largest value, each phase on its own).\n\n"
            + "\n".join(lines) + "\n")
    print(text)
    out = {"date": time.strftime("%Y-%m-%d %H:%M"), "machine": machine, "command": command, "config": args.config,
           "sets": args.sets, "dx": args.dx,
           "particles": n, "runs": runs, "median_ms": med}
    if not args.no_doc:
        from sph_taichi.analysis import write_doc_section

        (ROOT / "docs" / f"benchmark_{args.section}.json").write_text(json.dumps(out, indent=2) + "\n")
        write_doc_section(ROOT / "docs" / "benchmarks.md", args.section, text, "# Benchmarks\n")
    return 0


if __name__ == "__main__":
    from _common import run_main

    raise SystemExit(run_main(main))

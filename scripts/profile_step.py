"""Where the time of a step goes, and why a step costs more once the flow has developed.

    python scripts/profile_step.py                    # default dam break, 1 thread
    python scripts/profile_step.py --threads 2 --steps 100

Times the step of configs/dam_break.yaml (Taichi's kernel profiler) in three states of the same
particles: on their initial lattice (first steps), moved off it by a random jitter of up to
--jitter dx (positions only; nothing else changes), and after the column has collapsed for
--t-late seconds. The memory accesses are the same in all three (the particles are sorted by
cell every step), so a difference between the first two is the cost of neighbour tests whose
outcome no longer follows a pattern. The table gives the three walks (momentum, continuity, walls)
apart and the rest of the step. Prints a table and writes it into docs/benchmarks.md (section profile).
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path


ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--threads", type=int, default=1)
    from _common import positive
    ap.add_argument("--steps", type=positive(int), default=100)
    ap.add_argument("--jitter", type=float, default=0.25)
    ap.add_argument("--t-late", type=float, default=0.2)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a config override, as the CLI's --set (repeatable)")
    ap.add_argument("--no-doc", action="store_true")
    args = ap.parse_args(argv)
    import taichi as ti

    import sph_taichi  # noqa: F401
    from _common import jitter_fluid
    from sph_taichi.analysis import write_doc_section
    from sph_taichi.config import load_scene
    from sph_taichi.simulation import Simulation

    init = ti.init

    def profiled_init(*a, **k):  # the solver starts Taichi itself; the profiler rides along
        k["kernel_profiler"] = True
        return init(*a, **k)

    ti.init = profiled_init

    def fresh():
        scene = load_scene(ROOT / "configs" / "dam_break.yaml", ["numerics.t_end=10", "output.interval=10",
                                                                    f"runtime.threads={args.threads}", *args.set])
        return Simulation(scene)

    def measure(sim):
        s = sim.solver
        if not s.serial_light:  # the light passes would be parallel tasks beside the walks
            print("profile_step.py: runtime.light_passes runs the light passes in parallel here, so the kernel's "
                  "parallel tasks are not the walks alone: profile with --set runtime.light_passes=serial",
                  file=sys.stderr)
            raise SystemExit(2)
        for _ in range(5):
            dt, _ = s.next_dt()
            s.step(dt)
        ti.sync()
        ti.profiler.clear_kernel_profiler_info()
        t0 = time.perf_counter()
        for _ in range(args.steps):
            dt, _ = s.next_dt()
            s.step(dt)
        ti.sync()
        ms = (time.perf_counter() - t0) / args.steps * 1e3
        return ms, task_times(s), s.t

    def walk_tasks(solver) -> list[str]:
        """The walk each parallel (range-for) task of the step kernel belongs to, in the order the
        kernel offloads them: the outlet's walk (if any), the continuity walk (one task gathering,
        one per colour when it goes each pair once), the wall walk, then the momentum walk (likewise);
        with numerics.integrator verlet the wall walk and then one walk per colour for both rates, counted
        as the momentum walk.
        The light passes are serial tasks while runtime.light_passes runs them serially."""
        colours = solver.cells.n_colours
        if solver.verlet:  # numerics.integrator verlet: the wall walk, then one walk for both rates
            return (["walls"] if solver.has_walls else []) + ["momentum"] * colours
        names = ["outlet"] if solver.out_extrapolate else []
        names += ["continuity"] * (colours if solver.continuity_once else 1)
        names += ["walls"] if solver.has_walls else []
        names += ["momentum"] * (colours if solver.pair_once else 1)
        return names

    def walks_text(solver, counts) -> str:
        if solver.verlet:
            return (f"numerics.integrator verlet: one walk for the continuity and momentum sums in "
                    f"{counts['momentum']} task(s), each pair once")
        return (f"the continuity walk in {counts['continuity']} and the momentum walk in {counts['momentum']} "
                f"task(s): runtime.pair_walk {'once' if solver.pair_once else 'gather'}")

    def task_times(solver):
        """ms per step of each walk, from Taichi's kernel profiler."""
        import re

        from taichi.profiler import kernel_profiler as kp

        prof = kp.get_default_kernel_profiler()
        prof._update_records()
        prof._count_statistics()
        tasks = []
        for name, r in prof._statistical_results.items():
            m = re.match(r"_step_.*_kernel_(\d+)_range_for$", name)
            if m:
                tasks.append((int(m.group(1)), r.total_time / args.steps))
        names = walk_tasks(solver)
        if len(tasks) != len(names):
            print(f"profile_step.py: the step kernel has {len(tasks)} parallel tasks where its walks make "
                  f"{len(names)} ({', '.join(names)}): walk_tasks does not know this kernel's walks",
                  file=sys.stderr)
            raise SystemExit(2)
        out = {"continuity": 0.0, "walls": 0.0, "momentum": 0.0, "outlet": 0.0}
        for (_, t), name in zip(sorted(tasks), names):
            out[name] += t
        out["tasks"] = {k: names.count(k) for k in ("continuity", "momentum")}
        return out

    rows = []
    sim = fresh()
    n = sim.n_initial
    ms, tasks, t = measure(sim)
    rows.append(("on the lattice (first steps)", t, ms, tasks))
    sim = fresh()
    jitter_fluid(sim.solver, args.jitter)
    ms, tasks, t = measure(sim)
    rows.append((f"jittered by up to {args.jitter:g} dx", t, ms, tasks))
    sim = fresh()
    sim.run(progress=False, t_end=args.t_late)
    ms, tasks, t = measure(sim)
    rows.append((f"developed (after t = {args.t_late:g} s)", t, ms, tasks))

    lines = ["## Where the time of a step goes", "",
             f"Command: `python scripts/profile_step.py {' '.join(argv if argv is not None else sys.argv[1:])}`"
             f" ({time.strftime('%Y-%m-%d %H:%M')}, {platform.machine()}, {os.cpu_count()} cores, "
             f"{args.threads} thread(s); configs/dam_break.yaml, {n:,} particles, f32, {args.steps} steps per state). "
             f"The walks are the step kernel's parallel tasks ({walks_text(sim.solver, rows[0][3]['tasks'])}); "
             "the rest is the light passes (kick, drift, binning, equation of state).", "",
             "| state | t | ms per step | momentum walk | continuity walk | wall walk | rest |",
             "|---|---|---|---|---|---|---|"]
    for label, t, ms, tasks in rows:
        a, b, c = tasks["momentum"], tasks["continuity"], tasks["walls"]
        cont = "in the momentum walk" if sim.solver.verlet else f"{b:.2f} ms"
        lines.append(f"| {label} | {t:.4f} s | {ms:.2f} | {a:.2f} ms | {cont} | {c:.2f} ms "
                     f"| {ms - a - b - c:.2f} ms |")
    base, jit, late = rows[0][2], rows[1][2], rows[2][2]
    lines += ["", f"A step costs {jit / base:.2f} times as much once the same particles are off their lattice, and "
              f"{late / base:.2f} times after the collapse. Whether a candidate in the cells around a particle lies "
              "within 2h (about a third do) follows a regular pattern on the lattice, which the processor's branch "
              "predictor learns; off the lattice it is random, and every mispredicted test costs a pipeline flush. "
              "The throughput benchmark therefore reports the jittered rate beside the lattice one."]
    text = "\n".join(lines) + "\n"
    print(text)
    if not args.no_doc:
        write_doc_section(ROOT / "docs" / "benchmarks.md", "profile", text, "# Benchmarks\n")
    return 0


if __name__ == "__main__":
    from _common import run_main

    raise SystemExit(run_main(main))

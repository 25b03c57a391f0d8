"""Time to solution on the default dam break against its front error, side by side in one run:
the shipped settings and the variants that trade steps for accuracy (CFL number, sound speed).

    python scripts/benchmark_time_to_solution.py             # shipped dx, to t = 0.4 s (~10 min on 2 cores)
    python scripts/benchmark_time_to_solution.py --dx 0.004 --t-end 0.3    # a quick look

Each variant runs configs/dam_break.yaml to t_end with frames every 5 ms (not written to disk)
and records wall seconds per simulated second (the whole run loop, the observer's front
measurement included) and the front error against Martin and Moyce, Table 2 (RMS of Z, with the
best time shift and unshifted). Kernels are compiled by a warm-up run first, so no variant pays
for the compiler. Prints a table and writes it, with the JSON, into docs/.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from sph_taichi.analysis import data_path, front_error, read_reference_csv, surge_front, write_doc_section  # noqa: E402

A = 0.146
VARIANTS = [
    ("shipped (cfl 0.2, c0 = 10 u_ref)", []),
    ("cfl 0.3", ["numerics.cfl=0.3"]),
    ("cfl 0.4", ["numerics.cfl=0.4"]),
    ("cfl 0.4, cfl_force 0.4", ["numerics.cfl=0.4", "numerics.cfl_force=0.4"]),
    ("c0 = 7 u_ref", ["numerics.c0_factor=7"]),
]
INTRO = "# Benchmarks\n\nMeasured by the scripts named in each section.\n"


def one(overrides: list[str], t_end: float, table) -> dict | None:
    from sph_taichi.config import load_scene
    from sph_taichi.simulation import Simulation

    scene = load_scene(ROOT / "configs" / "dam_break.yaml",
                       [f"numerics.t_end={t_end}", "output.interval=0.005", *overrides])
    sim = Simulation(scene)
    times, fronts = [], []

    def observe(s, snap):
        times.append(s.t)
        fronts.append(surge_front(snap, s.params.dx))

    summary = sim.run(progress=False, observers=(observe,))
    if table is None:  # the warm-up
        return None
    t = np.array(times)
    T_last = t[-1] * math.sqrt(2 * 9.81 / A)
    err = front_error(t, np.array(fronts), A, table=table, t_range=(0.8, min(3.3, T_last)))
    return {"status": summary["status"], "t": summary["t"], "steps": summary["steps"],
            "particles": summary["n_particles"], "loop_s": summary["loop_s"],
            "wall_s_per_simulated_s": summary["wall_s_per_simulated_s"],
            "dt_limits": summary["dt_limit_counts"], "front_rms": err["rms"], "front_rms_shifted": err["rms_shifted"],
            "shift": err["shift"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=None, help="particle spacing (default: the config's 0.002)")
    ap.add_argument("--t-end", type=float, default=0.4)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--no-doc", action="store_true", help="print only; leave docs/ alone")
    ap.add_argument("--variant", action="append", default=None, metavar="LABEL=KEY=VALUE[,KEY=VALUE...]",
                    help="run these settings instead of the default list (repeatable); the first is the "
                         "baseline of the speed-up column, e.g. --variant 'cfl 0.5=numerics.cfl=0.5'")
    args = ap.parse_args(argv)
    variants = VARIANTS
    if args.variant:
        variants = []
        for v in args.variant:
            label, _, rest = v.partition("=")
            if not label:
                ap.error(f"--variant {v!r}: give LABEL=KEY=VALUE[,KEY=VALUE...] (LABEL alone for the shipped settings)")
            variants.append((label, [o for o in rest.split(",") if o]))
    from sph_taichi.runtime import init_taichi

    rt = init_taichi("cpu", "f32", args.threads)
    table = read_reference_csv(data_path("martin_moyce_1952_n2_2_a2.25in_front_table2.csv"))
    extra = [f"numerics.dx={args.dx}"] if args.dx else []
    one(extra, 0.001, None)  # warm-up: compile the kernels
    rows = []
    for label, overrides in variants:
        r = one(extra + overrides, args.t_end, table)
        r["label"] = label
        rows.append(r)
        print(f"{label}: {r['status']}, {r['steps']} steps, {r['wall_s_per_simulated_s']:.0f} wall s per simulated s, "
              f"front RMS {100 * r['front_rms_shifted']:.2f} % shifted ({r['shift']:+.3f}), "
              f"{100 * r['front_rms']:.2f} % unshifted", flush=True)
    base = rows[0]
    lines = ["| settings | status | steps | wall s per simulated s | speed-up | front RMS, shifted | shift in T "
             "| front RMS, unshifted |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['label']} | {r['status']} | {r['steps']} | {r['wall_s_per_simulated_s']:.0f} | "
                     f"{base['wall_s_per_simulated_s'] / r['wall_s_per_simulated_s']:.2f} x | "
                     f"{100 * r['front_rms_shifted']:.2f} % | {r['shift']:+.3f} | {100 * r['front_rms']:.2f} % |")
    machine = (f"{platform.machine()}, {os.cpu_count()} cores, {rt['threads']} threads, "
               f"Python {platform.python_version()}")
    command = "python scripts/benchmark_time_to_solution.py " + " ".join(argv if argv is not None else sys.argv[1:])
    text = (f"## Time to solution of the dam break against its front error\n\nCommand: `{command.strip()}` "
            f"({time.strftime('%Y-%m-%d')}, {machine}; configs/dam_break.yaml, {base['particles']:,} particles, "
            f"to t = {args.t_end:g} s). Wall seconds per simulated second of the whole run loop (the front "
            f"measurement every 5 ms included, kernels compiled beforehand); front error against Martin and "
            f"Moyce (1952), Table 2, 0.8 <= T <= 3.3.\n\n" + "\n".join(lines) + "\n")
    print(text)
    if not args.no_doc:
        (ROOT / "docs" / "time_to_solution.json").write_text(json.dumps(
            {"date": time.strftime("%Y-%m-%d %H:%M"), "machine": machine, "command": command.strip(), "rows": rows},
            indent=2) + "\n")
        write_doc_section(ROOT / "docs" / "benchmarks.md", "time_to_solution", text, INTRO)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

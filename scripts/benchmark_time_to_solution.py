"""Time to solution on the default dam break against its front error, side by side in one run:
the shipped settings and the variants that trade steps for accuracy (CFL number, sound speed).

    python scripts/benchmark_time_to_solution.py             # shipped dx, to t = 0.4 s (~10 min on 2 cores)
    python scripts/benchmark_time_to_solution.py --dx 0.004 --t-end 0.3    # a quick look
    python scripts/benchmark_time_to_solution.py --against /tmp/old-checkout   # and an older tree, side by side

With --against, the CLI of that checkout (its own configs/dam_break.yaml) and of this tree run the
default dam break to t_end one after the other, each in a fresh process, frames off; the table
gets their wall seconds per simulated second (code and shipped settings of then against now).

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
    # the config of ef8b429 (the start of the speed work): every shipped setting changed since then
    ("settings before 2026-12-13 (cfl 0.2, cells 2h + 0.1h, h = 1.3 dx, walls in the artificial viscosity)",
     ["numerics.cfl=0.2", "numerics.link_cell_skin=0.1", "numerics.h_over_dx=1.3",
      "numerics.artificial_viscosity_walls=true"]),
    ("cfl 0.2", ["numerics.cfl=0.2"]),
    ("cfl 0.4", ["numerics.cfl=0.4"]),
    ("shipped (cfl 0.6, c0 = 10 u_ref)", []),
    ("cfl 0.8", ["numerics.cfl=0.8"]),
    ("cfl 0.6, c0 = 7 u_ref", ["numerics.c0_factor=7"]),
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


def cli_side_by_side(old_tree: Path, t_end: float, threads, extra: list[str]) -> list[dict]:
    """The default dam break through the CLI of an older checkout and of this tree."""
    import subprocess
    import tempfile

    rows = []
    for label, tree in (("before", old_tree.resolve()), ("now", ROOT)):
        commit = subprocess.run(["git", "-C", str(tree), "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True).stdout.strip() or "?"
        with tempfile.TemporaryDirectory() as tmp:
            cmd = [sys.executable, "-m", "sph_taichi", "configs/dam_break.yaml", "--out", f"{tmp}/run",
                   "--set", f"numerics.t_end={t_end}", "--set", f"output.interval={t_end}",
                   "--set", "output.frames=false", *[a for o in extra for a in ("--set", o)]]
            if threads:
                cmd += ["--set", f"runtime.threads={threads}"]
            env = {**os.environ, "PYTHONPATH": str(tree)}
            proc = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True)
            try:
                s = json.loads(Path(f"{tmp}/run/summary.json").read_text())
            except OSError:
                raise SystemExit(f"the CLI of {tree} failed (exit {proc.returncode}):\n{proc.stderr[-2000:]}")
        rows.append({"label": label, "tree": str(tree), "commit": commit, "status": s["status"], "steps": s["steps"],
                     "wall_s_per_simulated_s": s["wall_s_per_simulated_s"]})
        print(f"CLI {label} ({commit}): {s['steps']} steps, {s['wall_s_per_simulated_s']:.0f} wall s per simulated s",
              flush=True)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dx", type=float, default=None, help="particle spacing (default: the config's 0.002)")
    ap.add_argument("--t-end", type=float, default=0.4)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--no-doc", action="store_true", help="print only; leave docs/ alone")
    ap.add_argument("--against", type=Path, default=None, metavar="TREE",
                    help="also run the CLI of an older checkout and of this tree side by side")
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
    cli_rows = cli_side_by_side(args.against, args.t_end, args.threads, extra) if args.against else []
    base = rows[0]
    lines = ["| settings | status | steps | wall s per simulated s | speed-up | front RMS, shifted | shift in T "
             "| front RMS, unshifted |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['label']} | {r['status']} | {r['steps']} | {r['wall_s_per_simulated_s']:.0f} | "
                     f"{base['wall_s_per_simulated_s'] / r['wall_s_per_simulated_s']:.2f} x | "
                     f"{100 * r['front_rms_shifted']:.2f} % | {r['shift']:+.3f} | {100 * r['front_rms']:.2f} % |")
    if cli_rows:
        old, new = cli_rows
        lines += ["", "The CLI, side by side (`python -m sph_taichi configs/dam_break.yaml --set numerics.t_end=... "
                  "--set output.frames=false`, each tree with its own config, one after the other):", "",
                  "| tree | commit | status | steps | wall s per simulated s | speed-up |", "|---|---|---|---|---|---|"]
        for r in cli_rows:
            lines.append(f"| {r['label']} | {r['commit']} | {r['status']} | {r['steps']} | "
                         f"{r['wall_s_per_simulated_s']:.0f} | "
                         f"{old['wall_s_per_simulated_s'] / r['wall_s_per_simulated_s']:.2f} x |")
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
            {"date": time.strftime("%Y-%m-%d %H:%M"), "machine": machine, "command": command.strip(), "rows": rows,
             "cli": cli_rows},
            indent=2) + "\n")
        write_doc_section(ROOT / "docs" / "benchmarks.md", "time_to_solution", text, INTRO)
    return 0


if __name__ == "__main__":
    from _common import run_main

    raise SystemExit(run_main(main))

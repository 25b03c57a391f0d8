"""Air only where it matters: the two-phase dam break with air in a band around the water, for
several band thicknesses, against the same run with the whole tank full of air.

    python scripts/benchmark_air_band.py                      # dx = 4 mm, to t = 0.3 s (~15 min, 1 thread)
    python scripts/benchmark_air_band.py --dx 0.008 --t-end 0.2 --bands 2 6    # a quick look

The scene is configs/dam_break_obstacle_two_phase.yaml (water 1000, air 1 kg/m^3) without its
obstacle, so that the surge runs freely to the far wall and its front can be compared with
Martin and Moyce (1952), Table 2, over 0.8 <= T <= 3.3. Each band keeps the config's floor layer
of air; "full tank" seeds air on every free node of the tank instead. Per run: particles, steps,
wall time of the run loop (kernels compiled beforehand by a short warm-up of each layout), the
front error against the experiment (RMS of Z, best time shift and unshifted) and the RMS
difference of the front from the full-tank run's, relative to the front position. Prints a table
and writes the `air_band` section of docs/benchmarks.md and docs/benchmark_air_band.json.
"""
from __future__ import annotations

import argparse
import copy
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
CONFIG = ROOT / "configs" / "dam_break_obstacle_two_phase.yaml"
INTRO = "# Benchmarks\n\nMeasured by the scripts named in each section.\n"


def scene_dict(dx: float, t_end: float, band, threads: int, prune=None) -> dict:
    """The config without its obstacle; band None: air on every free node of the tank; prune
    (every, beyond_h): far air deleted."""
    from sph_taichi.config.loader import read_yaml

    data = copy.deepcopy(read_yaml(CONFIG))
    data["solids"] = [s for s in data["solids"] if s.get("name") != "obstacle"]
    data["numerics"].update(dx=dx, t_end=t_end)
    data["output"] = {"interval": 0.005, "frames": False}
    data.pop("render", None)
    data.setdefault("runtime", {})["threads"] = threads
    if band is None:
        lo, hi = data["domain"]["min"], data["domain"]["max"]
        data["air"]["band_h"] = 0
        data["air"]["boxes"] = [{"name": "tank", "min": list(lo), "size": [b - a for a, b in zip(lo, hi)]}]
    else:
        data["air"]["band_h"] = band
    if prune is not None:
        data["air"]["prune_every"], data["air"]["prune_beyond_h"] = prune
    return data


def run(data: dict) -> dict:
    from sph_taichi.config import scene_from_dict
    from sph_taichi.simulation import Simulation

    sim = Simulation(scene_from_dict(data, source=str(CONFIG)))
    times, fronts = [], []

    def observe(s, snap):
        keep = (snap["kind"] == 0) & (snap["phase"] == 0)
        times.append(s.t)
        fronts.append(surge_front({k: v[keep] for k, v in snap.items()}, s.params.dx))

    summary = sim.run(progress=False, observers=(observe,))
    n_air = int(round(sim.initial.get("mass_air", 0.0) / sim.params.phases[1].mass))
    return {"status": summary["status"], "t": summary["t"], "steps": summary["steps"],
            "particles": summary["n_particles"], "air": n_air, "loop_s": summary["loop_s"],
            "pruned": int(summary.get("removed", {}).get("air", {}).get("far", 0)),
            "times": times, "fronts": fronts}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dx", type=float, default=0.004)
    ap.add_argument("--t-end", type=float, default=0.3)
    ap.add_argument("--bands", type=float, nargs="+", default=[2, 4, 6, 12],
                    help="band thicknesses in h (the config ships 6)")
    ap.add_argument("--prune", type=float, nargs=2, default=[20, 8], metavar=("EVERY", "BEYOND_H"),
                    help="the pruned rows: air.prune_every and air.prune_beyond_h (default 20 steps, 8 h)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--no-doc", action="store_true", help="print only; leave docs/ alone")
    args = ap.parse_args(argv)
    from sph_taichi.runtime import init_taichi

    init_taichi("cpu", "f32", args.threads)
    table = read_reference_csv(data_path("martin_moyce_1952_n2_2_a2.25in_front_table2.csv"))
    started = time.time()
    # warm-up: compile the two-phase kernels once (the layouts share them)
    run(scene_dict(args.dx, 0.002, args.bands[0], args.threads))
    prune = (int(args.prune[0]), args.prune[1])
    pruned = f"far air pruned (beyond {prune[1]:g} h, every {prune[0]} steps)"
    cases = ([("full tank", None, None), (f"full tank, {pruned}", None, prune)]
             + [(f"band {b:g} h", b, None) for b in args.bands] + [(f"band 6 h, {pruned}", 6, prune)])
    rows = []
    for label, band, pr in cases:
        r = run(scene_dict(args.dx, args.t_end, band, args.threads, pr))
        t, f = np.array(r["times"]), np.array(r["fronts"])
        T_last = t[-1] * math.sqrt(2 * 9.81 / A)
        err = front_error(t, f, A, table=table, t_range=(0.8, min(3.3, T_last)))
        r.update(label=label, band_h=band, front_rms=err["rms"], front_rms_shifted=err["rms_shifted"],
                 shift=err["shift"])
        rows.append(r)
        print(f"{label}: {r['status']}, {r['particles']} particles ({r['air']} air), {r['steps']} steps, "
              f"{r['loop_s']:.1f} s, front {100 * err['rms_shifted']:.2f} % shifted, {100 * err['rms']:.2f} % "
              "unshifted", flush=True)
    ref = rows[0]
    t_ref, f_ref = np.array(ref["times"]), np.array(ref["fronts"])
    lines = ["| air | status | particles at the end | air at the start | air pruned | steps | loop [s] | time vs full tank "
             "| front RMS, shifted | shift in T | front RMS, unshifted | front vs full tank (RMS) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        t, f = np.array(r["times"]), np.array(r["fronts"])
        common = t_ref[(t_ref >= 0.8 / math.sqrt(2 * 9.81 / A)) & (t_ref <= min(t[-1], t_ref[-1]))]
        diff = (np.interp(common, t, f) - np.interp(common, t_ref, f_ref)) / np.interp(common, t_ref, f_ref)
        r["front_vs_full"] = float(np.sqrt(np.mean(diff**2))) if common.size else math.nan
        lines.append(f"| {r['label']} | {r['status']} | {r['particles']:,} | {r['air']:,} | {r['pruned']:,} | "
                     f"{r['steps']} | "
                     f"{r['loop_s']:.1f} | {r['loop_s'] / ref['loop_s']:.2f} | {100 * r['front_rms_shifted']:.2f} % | "
                     f"{r['shift']:+.3f} | {100 * r['front_rms']:.2f} % | {100 * r['front_vs_full']:.2f} % |")
    machine = f"{platform.machine()}, {os.cpu_count()} cores, {args.threads} thread(s), Python {platform.python_version()}"
    command = "python scripts/benchmark_air_band.py " + " ".join(argv if argv is not None else sys.argv[1:])
    text = (f"## Air only where it matters: band thickness against a tank full of air\n\nCommand: `{command.strip()}` "
            f"({time.strftime('%Y-%m-%d %H:%M')}, {machine}, {(time.time() - started) / 60:.1f} min in all, load "
            f"average {os.getloadavg()[0]:.1f} at the end). `configs/dam_break_obstacle_two_phase.yaml` without the "
            f"obstacle (density ratio 1000), dx = {args.dx:g} m, to t = {args.t_end:g} s; every band keeps the "
            "config's floor layer of air. Front of the water against Martin and Moyce (1952), Table 2, "
            "0.8 <= T <= 3.3; \"front vs full tank\": RMS over the same times of the front's difference from the "
            "full-tank run, relative to its position.\n\n" + "\n".join(lines) + "\n")
    print(text)
    if not args.no_doc:
        keep = [{k: v for k, v in r.items() if k not in ("times", "fronts")} for r in rows]
        (ROOT / "docs" / "benchmark_air_band.json").write_text(json.dumps(
            {"date": time.strftime("%Y-%m-%d %H:%M"), "machine": machine, "command": command.strip(), "rows": keep},
            indent=2) + "\n")
        write_doc_section(ROOT / "docs" / "benchmarks.md", "air_band", text, INTRO)
    return 0


if __name__ == "__main__":
    from _common import run_main

    raise SystemExit(run_main(main))

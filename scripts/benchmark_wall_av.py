"""The dam break with and without the walls in the artificial viscosity (numerics.artificial_viscosity_walls).

    python scripts/benchmark_wall_av.py                  # a/dx = 10, 20, 40, 73
    python scripts/benchmark_wall_av.py --res 10 --out /tmp/wall_av

The artificial viscosity (alpha = 0.02) makes pairs of approaching particles; a wall particle at rest
that a sliding water particle approaches is such a pair, so next to a no-slip wall the term acts as a
friction, of first order in h like the term itself. The dam break of the benchmark matrix (shipped
options, t_end = 0.3 s, each run a process of its own, as in scripts/benchmark.py) is run three ways at
each resolution: the walls in the artificial viscosity, the walls out of it (the physical no-slip
viscosity stays; what configs/dam_break.yaml runs), and a free-slip tank (no viscous term and no
artificial viscosity with the walls).
Each run's front is compared with Martin and Moyce (best time shift, as `error`) and with the converged
reference front of docs/dam_break_reference.json (error_ref, and the mean lag in particle spacings).
Writes the `wall_av` section of docs/benchmarks.md and docs/benchmark_wall_av.json.
"""
from __future__ import annotations

import argparse
import multiprocessing as mp
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(ROOT))

VARIANTS = {
    "walls in": ["numerics.artificial_viscosity_walls=true"],
    "walls out": ["numerics.artificial_viscosity_walls=false"],
    "free-slip tank": ["solids.0.condition=free_slip"],
}


def shipped_variant(spec: dict) -> str:
    """The variant that configs/dam_break.yaml itself runs (``spec``: a run of the study)."""
    import benchmark

    return "walls in" if benchmark.av_walls({**spec, "overrides": []}) else "walls out"


def specs(resolutions, all_options: bool = False) -> list[dict]:
    """The shipped options in the three variants; with ``all_options`` every option set of the matrix,
    the walls out of the artificial viscosity."""
    import benchmark

    base = [s for s in benchmark.plan(["dam_break"], False, ["cpu"])
            if (all_options or s["default"]) and s["res"] in resolutions]
    if all_options:
        return [{**s, "variant": "walls out", "overrides": VARIANTS["walls out"]} for s in base]
    return [{**s, "variant": name, "overrides": extra} for s in base for name, extra in VARIANTS.items()]


def main(argv=None) -> int:
    import benchmark
    from _common import load_average, markdown_table, save_benchmark, short_machine

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--res", type=float, nargs="+", default=[10, 20, 40, 73], help="a/dx of the runs")
    ap.add_argument("--jobs", type=int, default=2, help="runs at a time (one Taichi thread each)")
    from _common import out_folder
    ap.add_argument("--out", type=out_folder, default=ROOT / "docs", help="folder of benchmarks.md and the JSON")
    ap.add_argument("--all-options", action="store_true",
                    help="every option set of the matrix (momentum form, kernel, precision) with the walls out, "
                         "and its Pareto front of run time against error_ref (section wall_av_matrix)")
    args = ap.parse_args(argv)
    todo = specs(args.res, args.all_options)
    if not todo:
        print(f"benchmark_wall_av.py: the matrix has no dam-break resolution among --res {args.res}", file=sys.stderr)
        return 2
    shipped = shipped_variant(todo[0])
    ref = benchmark.load_reference(Path(args.out))
    started = time.time()
    with mp.get_context("spawn").Pool(args.jobs, maxtasksperchild=1) as pool:
        rows = benchmark.run_fronts(
            pool, todo, ref, lambda rec: f"a/dx = {rec['res']:g}, {rec['variant']}: {rec['status']}, error "
            f"{benchmark.fmt(rec['error'])}, error_ref {benchmark.fmt(rec['error_ref'])}, lag {rec['lag_dx']:+.2f} dx")
    if args.all_options:
        rows.sort(key=lambda r: (r["res"], benchmark.label(r)))
    table = markdown_table(
        ["a/dx", "options" if args.all_options else "artificial viscosity", "status", "steps", "run [s]",
         "error (Martin and Moyce, best shift)", "best shift", "error_ref", "mean lag behind the reference [dx]"],
        [[f"{r['res']:g}", (benchmark.label(r) + (" (shipped)" if r["default"] else "")) if args.all_options
          else r["variant"] + (" (shipped)" if r["variant"] == shipped else ""), r["status"],
          f"{r.get('steps', 0):,}", benchmark.fmt(r.get("run_s"), ".2f"),
          benchmark.fmt(r["error"]), r.get("note", "").replace("best shift ", ""), benchmark.fmt(r["error_ref"]),
          f"{r['lag_dx']:+.2f}"] for r in rows])
    if args.all_options:
        front = benchmark.pareto(rows, "error_ref")
        table += ("\n\nPareto front (run time, error_ref), the walls out of the artificial viscosity for every set: "
                  + (", ".join(f"{benchmark.label(r)} at {r['res']:g}" for r in front) or "none") + ".\n\n"
                  + "Shipped options (error_ref): " + benchmark.default_verdict("dam_break", rows, "error_ref") + "\n")
    where = (f"the reference front of `{benchmark.REF_FILE}` (a/dx = {ref['res']:g}, made with "
             f"{benchmark.walls_text(ref)})") if ref is not None else "no reference front (error_ref is nan)"
    title = ("Every option set with the walls out of the artificial viscosity" if args.all_options
             else "The walls in the artificial viscosity (numerics.artificial_viscosity_walls)")
    what = ("every option set of the matrix's dam break (t_end = 0.3 s) with `numerics.artificial_viscosity_walls: "
            "false`" if args.all_options else
            "the shipped\noptions of the matrix (paper/cubic/f32, t_end = 0.3 s)")
    text = f"""## {title}

Command: `python scripts/benchmark_wall_av.py {' '.join(argv if argv is not None else sys.argv[1:])}`
({time.strftime('%Y-%m-%d %H:%M')}, {short_machine()}, load average {load_average():.1f} at the end,
{time.time() - started:.0f} s in all, {args.jobs} runs at a time). `configs/dam_break.yaml` with {what},
each run a process of its own, one Taichi thread; against {where}. The lag is the mean over the
reference's times of (Z - Z_ref) a/dx: negative behind it. run: the time loop after its first output
interval (as in the matrix).

{table}
"""
    save_benchmark(args.out, "wall_av_matrix" if args.all_options else "wall_av", short_machine(), rows, text)
    return 0


if __name__ == "__main__":
    from _common import run_main

    raise SystemExit(run_main(main))

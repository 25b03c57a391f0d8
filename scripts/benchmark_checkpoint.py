"""What output.checkpoint costs: the time and size of one checkpoint.npz, and a whole run with and without it.

    python scripts/benchmark_checkpoint.py                 # 4k (the default dam break) and 80k particles
    python scripts/benchmark_checkpoint.py --sizes 0.004 --t-end 0.02 --no-doc
    python scripts/benchmark_checkpoint.py --sizes 0.004 --t-end 1 --interval 0.02 --section checkpoint_default

For each spacing of the default dam break: the copy of every solver field out of Taichi (checkpoint.collect)
and the write of the file (checkpoint.write), the median of --repeats, and the file's size per particle. Then the
run loop of the default dam break to --t-end with an output every --interval, through the CLI's run folder,
with output.checkpoint true and false, taking turns (--rounds each), so a drift of the machine's speed falls on
both. The checkpoint is written by the frame writer's thread behind the frames, so the loop waits only for the
copy. Writes the `checkpoint` section of docs/benchmarks.md and docs/benchmark_checkpoint.json.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from _common import command, load_average, markdown_table, save_benchmark, short_machine  # noqa: E402


def one_checkpoint(dx: float, repeats: int, threads: int) -> dict:
    from sph_taichi import checkpoint
    from sph_taichi.config import load_scene
    from sph_taichi.simulation import Simulation

    scene = load_scene(ROOT / "configs" / "dam_break.yaml", [f"numerics.dx={dx}", f"runtime.threads={threads}"])
    sim = Simulation(scene)
    loop = {"out_index": 1, "next_out": 0.02, "entries": [], "resumes": []}
    collect_s, write_s = [], []
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / checkpoint.NAME
        for _ in range(repeats):
            t0 = time.perf_counter()
            arrays = checkpoint.collect(sim, loop)
            t1 = time.perf_counter()
            checkpoint.write(path, arrays)
            t2 = time.perf_counter()
            collect_s.append(t1 - t0)
            write_s.append(t2 - t1)
        size = path.stat().st_size
    n = sim.solver.state.n_active
    return {"dx": dx, "particles": n, "capacity": sim.solver.capacity, "collect_ms": 1e3 * statistics.median(collect_s),
            "write_ms": 1e3 * statistics.median(write_s), "bytes": size, "bytes_per_particle": size / n,
            "field_bytes_per_particle": sim.solver.nbytes_per_particle()}


def one_run(flag: bool, t_end: float, interval: float, threads: int) -> dict:
    """The run loop into a run folder, with checkpoint.collect timed (the first call compiles Taichi's copies
    out of the fields)."""
    import statistics as st

    from sph_taichi import checkpoint
    from sph_taichi.config import load_scene
    from sph_taichi.output.run_folder import RunFolder
    from sph_taichi.simulation import Simulation

    scene = load_scene(ROOT / "configs" / "dam_break.yaml", [
        f"numerics.t_end={t_end}", f"output.interval={interval}", "render=null",
        f"output.checkpoint={'true' if flag else 'false'}", f"runtime.threads={threads}"])
    sim = Simulation(scene)
    original, times = checkpoint.collect, []

    def timed(*a, **k):
        t0 = time.perf_counter()
        out = original(*a, **k)
        times.append(time.perf_counter() - t0)
        return out

    checkpoint.collect = timed
    try:
        with tempfile.TemporaryDirectory() as tmp:
            summary = sim.run(RunFolder(Path(tmp) / "run"), progress=False)
    finally:
        checkpoint.collect = original
    return {"checkpoint": flag, "particles": int(sim.solver.state.n_active), "loop_s": summary["loop_s"],
            "blocked_s": summary["output"]["blocked_s"],
            "frames": summary["output"]["frames"], "steps": summary["steps"], "checkpoints": len(times),
            "first_ms": 1e3 * times[0] if times else None,
            "later_ms": 1e3 * st.median(times[1:]) if len(times) > 1 else None}


def first_copy_here(threads: int) -> None:
    """(--first-copy, in a fresh process) the first checkpoint.collect of the default dam break, printed as JSON."""
    import json

    from sph_taichi import checkpoint
    from sph_taichi.config import load_scene
    from sph_taichi.simulation import Simulation

    sim = Simulation(load_scene(ROOT / "configs" / "dam_break.yaml", [f"runtime.threads={threads}"]))
    t0 = time.perf_counter()
    checkpoint.collect(sim, {"out_index": 1, "next_out": 0.02, "entries": [], "resumes": []})
    print(json.dumps({"first_ms": 1e3 * (time.perf_counter() - t0)}))


def first_copies(threads: int, repeats: int) -> list[dict]:
    """The first copy of a fresh process with Taichi's kernel cache empty, then filled by that process, in a
    cache of its own (``repeats`` times each)."""
    import json
    import os
    import subprocess

    out = []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as cache:
            for state in ("empty", "filled"):
                proc = subprocess.run([sys.executable, __file__, "--first-copy", "--threads", str(threads)],
                                      capture_output=True, text=True, check=True,
                                      env=dict(os.environ, TI_OFFLINE_CACHE_FILE_PATH=cache))
                ms = json.loads(proc.stdout.strip().splitlines()[-1])["first_ms"]
                out.append({"kernel_cache": state, "first_ms": ms})
                print(out[-1], flush=True)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=float, nargs="+", default=[0.004, 0.00077], help="dx of the dam break")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--t-end", type=float, default=0.1)
    ap.add_argument("--interval", type=float, default=0.002, help="output interval of the run (default 0.002 s)")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--no-doc", action="store_true")
    from _common import out_folder
    ap.add_argument("--out", type=out_folder, default=ROOT / "docs")
    ap.add_argument("--section", default="checkpoint",
                    help="section of docs/benchmarks.md (and docs/benchmark_<section>.json) to write")
    ap.add_argument("--first-copy", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.first_copy:
        first_copy_here(args.threads)
        return 0
    import os

    os.chdir(ROOT)
    started = time.perf_counter()
    sizes = [one_checkpoint(dx, args.repeats, args.threads) for dx in args.sizes]
    fresh = first_copies(args.threads, args.rounds)
    cold = statistics.median(r["first_ms"] for r in fresh if r["kernel_cache"] == "empty")
    warm = statistics.median(r["first_ms"] for r in fresh if r["kernel_cache"] == "filled")
    runs = []
    for _ in range(args.rounds):
        for flag in (True, False):
            runs.append(one_run(flag, args.t_end, args.interval, args.threads))
            print(runs[-1], flush=True)
    rows = [[f"{r['dx']:g}", f"{r['particles']:,}", f"{r['capacity']:,}", f"{r['collect_ms']:.1f}",
             f"{r['write_ms']:.1f}", f"{r['bytes'] / 2**20:.1f} MiB", f"{r['bytes_per_particle']:.0f}",
             f"{r['field_bytes_per_particle']}"] for r in sizes]
    with_ck = [r["loop_s"] for r in runs if r["checkpoint"]]
    without = [r["loop_s"] for r in runs if not r["checkpoint"]]
    run_rows = [[("true" if r["checkpoint"] else "false"), f"{r['frames']}", f"{r['steps']:,}", f"{r['loop_s']:.2f}",
                 f"{r['blocked_s']:.2f}", f"{r['first_ms']:.0f}" if r["first_ms"] else "-",
                 f"{r['later_ms']:.1f}" if r["later_ms"] else "-"] for r in runs]
    firsts = [r["first_ms"] for r in runs if r["first_ms"]]
    laters = [r["later_ms"] for r in runs if r["later_ms"]]
    extra = statistics.median(with_ck) / statistics.median(without) - 1.0
    blocked_with = [r["blocked_s"] for r in runs if r["checkpoint"]]
    blocked_without = [r["blocked_s"] for r in runs if not r["checkpoint"]]
    per_output = (statistics.median(with_ck) - statistics.median(without)) / max(runs[0]["frames"], 1)
    every = runs[0]["steps"] / max(runs[0]["frames"] - 1, 1)
    worst = (", a worst case. At the default interval (t_end / 50) a run has 50 outputs over thousands of steps "
             "(section checkpoint_default: the default dam break)") if every < 100 else ""
    title = "" if args.section == "checkpoint" else f", {args.section}"
    text = f"""## What a checkpoint costs (output.checkpoint{title})

Command: `{command()}` ({time.strftime('%Y-%m-%d %H:%M')}, {short_machine()}, {args.threads} threads, load average
{load_average():.2f}; {(time.perf_counter() - started) / 60:.1f} min).

One checkpoint of the default dam break: the copy of every solver field out of Taichi, the write of the file
(uncompressed npz, replaced atomically), the median of {args.repeats}; its size per particle beside the
fields' bytes per unit of capacity (the file holds the whole capacity, and the link cells):

{markdown_table(["dx [m]", "particles", "capacity", "collect [ms]", "write [ms]", "file", "file bytes per particle",
                 "field bytes per unit of capacity"], rows)}

The run loop of the default dam break to t = {args.t_end:g} s with an output every {args.interval:g} s, with and without
the checkpoint, taking turns ({args.rounds} rounds). The write happens in the frame writer's thread behind the
frame; the loop waits for the copy (part of "blocked", the time the loop spent on outputs):

{markdown_table(["output.checkpoint", "frames", "steps", "loop [s]", "blocked on outputs [s]",
                 "first checkpoint's copy [ms]", "later copies, median [ms]"], run_rows)}

- The first checkpoint of a process takes {statistics.median(firsts):.0f} ms here: Taichi compiles (or loads from
  its kernel cache) the kernels that copy the fields out, one for each group of fields of one shape and type. In fresh
  processes ({args.rounds} each, the default dam break) it takes {cold:.0f} ms with the kernel cache empty and
  {warm:.0f} ms with it filled. The later copies take {statistics.median(laters):.1f} ms each.
- The loop medians are {statistics.median(with_ck):.2f} s with and {statistics.median(without):.2f} s without
  ({100 * extra:+.1f} %, {1e3 * per_output:.1f} ms per output); the time the loop waited on its outputs differs
  by {statistics.median(blocked_with) - statistics.median(blocked_without):.2f} s (medians), the first copy and
  the later ones. Here an output comes every {every:.0f} steps of a
  {runs[0]['particles']:,}-particle scene{worst}.
"""
    print(text)
    if not args.no_doc:
        save_benchmark(args.out, args.section, short_machine(), {"sizes": sizes, "runs": runs, "first_copies": fresh},
                       text)
    return 0


if __name__ == "__main__":
    from _common import run_main

    raise SystemExit(run_main(main))

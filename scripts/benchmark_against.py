"""Any shipped scene through the real CLI of this checkout and of another, side by side.

    python scripts/benchmark_against.py --against /tmp/base --config dam_break_obstacle_two_phase.yaml \\
        --set numerics.t_end=0.1 --rounds 3 --threads 2
    python scripts/benchmark_against.py --against /tmp/base --config two_layer.yaml --set numerics.t_end=0.2 --no-doc
    python scripts/benchmark_against.py --against /tmp/base --config dam_break.yaml --cold --set numerics.t_end=0.01
    python scripts/benchmark_against.py --against . --config dam_break.yaml --this-set runtime.fast_math=false

Each run is `python -m sph_taichi CONFIG --set ...` in the checkout's own folder (its own code and its
own copy of the config), without frames or rendering, into a temporary folder that is removed after
its summary.json is read. The two checkouts take turns, --rounds runs each, after one untimed run of
each that fills its kernel cache. The numbers come from summary.json: the stepping loop's wall time per
simulated second and particle-steps per second (the set-up is outside the loop, and the step kernel
loads from the filled cache at the first step), the steps, the end state (maximum density error,
whether each phase's mass is exact), so that a faster run that changed the flow shows it, and the
set-up time before the loop (loading or compiling the set-up's kernels, building the particles).

With --cold every run starts from an empty kernel cache of its own (TI_OFFLINE_CACHE_FILE_PATH, removed
after the run) and there is no untimed run: the set-up and the loop then include compiling the scene's
kernels (the step kernel compiles at the first step). --this-set overrides a key for this tree's runs
only, so that with --against . one checkout compares two settings through its CLI.

Prints a table; writes benchmark_<section>.json into --out (default docs/) and, unless --no-doc, the
section of docs/benchmarks.md (--section, default against_<config stem>). A run that fails stops the
comparison with its output (exit code 1).
"""

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from _common import check_scene, checkout_commit  # noqa: E402

QUIET = ["output.frames=false", "render=null"]
NEEDED = ("status", "t", "steps", "n_particles", "loop_s", "particle_steps_per_s", "wall_s_per_simulated_s", "final")


def run_cli(root: Path, config: str, sets: list[str], cold: bool = False) -> dict:
    """One run of the CLI of checkout ``root``; its summary.json, or a RuntimeError with its output. ``cold``:
    in an empty kernel cache of its own."""
    out = Path(tempfile.mkdtemp(prefix="sph_against_"))
    try:
        cmd = [sys.executable, "-m", "sph_taichi", str(root / "configs" / config), "--out", str(out / "run"),
               "--quiet"]
        for s in QUIET + sets:
            cmd += ["--set", s]
        env = dict(os.environ, PYTHONPATH=str(root))  # that checkout's package, whatever is installed
        if cold:
            env["TI_OFFLINE_CACHE_FILE_PATH"] = str(out / "kernel_cache")
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=root, env=env)
        summary = out / "run" / "summary.json"
        if proc.returncode != 0 or not summary.exists():
            raise RuntimeError(f"{root}: `{' '.join(cmd)}` exited with {proc.returncode}:\n"
                               f"{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}")
        s = json.loads(summary.read_text())
        if cold:  # what the run compiled into its own cache (none: the variable did not reach it)
            cache = out / "kernel_cache"
            s["kernel_cache_files"] = sum(1 for f in cache.rglob("*") if f.is_file()) if cache.exists() else 0
        missing = [k for k in NEEDED if k not in s]
        if missing:
            raise RuntimeError(f"{root}: its summary.json has no {', '.join(missing)} (a checkout older than "
                               "these keys cannot be compared)")
        if s["status"] != "ok" or not s["particle_steps_per_s"] > 0:
            raise RuntimeError(f"{root}: the run ended with status {s['status']} at t = {s.get('t')} s: "
                               f"{s.get('message', '')}; a run that stopped early is not timed")
        return s
    finally:
        shutil.rmtree(out, ignore_errors=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--against", type=Path, required=True, metavar="TREE", help="the other checkout")
    ap.add_argument("--config", required=True, help="a shipped config (configs/), the same name in both trees")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                    help="config override for both trees (repeatable)")
    ap.add_argument("--this-set", dest="this_sets", action="append", default=[], metavar="KEY=VALUE",
                    help="config override for this tree's runs only (repeatable)")
    ap.add_argument("--threads", type=int, default=None, help="runtime.threads (default: the config's)")
    ap.add_argument("--rounds", type=int, default=3, help="timed runs per checkout, taking turns")
    ap.add_argument("--section", default=None, help="docs section and JSON name (default against_<config stem>)")
    from _common import out_folder
    ap.add_argument("--out", type=out_folder, default=ROOT / "docs", help="folder of the JSON (default docs/)")
    ap.add_argument("--no-doc", action="store_true", help="leave docs/benchmarks.md alone")
    ap.add_argument("--cold", action="store_true",
                    help="every run from an empty kernel cache (its set-up time is then the compilation)")
    args = ap.parse_args(argv)
    other = args.against.resolve()
    if not (other / "configs" / args.config).exists():
        ap.error(f"--against {other}: no configs/{args.config} there")
    if not (ROOT / "configs" / args.config).exists():
        ap.error(f"--config {args.config}: no such file in {ROOT / 'configs'}")
    sets = list(args.sets) + ([f"runtime.threads={args.threads}"] if args.threads else [])
    section = args.section or "against_" + Path(args.config).stem
    trees = [("against", other), ("this tree", ROOT)]
    tree_sets = {"against": sets, "this tree": sets + list(args.this_sets)}
    check_scene(ROOT / "configs" / args.config, tree_sets["this tree"])  # the other tree's schema may differ
    started = time.time()
    runs = {label: [] for label, _ in trees}
    cli_runs = 0
    try:
        if not args.cold:
            for label, root in trees:  # fill each checkout's kernel cache
                run_cli(root, args.config, tree_sets[label])
                cli_runs += 1
        for k in range(args.rounds):
            for label, root in trees:
                s = run_cli(root, args.config, tree_sets[label], args.cold)
                cli_runs += 1
                runs[label].append(s)
                print(f"round {k + 1}, {label}: {s['particle_steps_per_s'] / 1e6:.3f} M particle-steps/s, "
                      f"{s['wall_s_per_simulated_s']:.1f} wall s per simulated s, {s['steps']} steps, "
                      f"set-up {s.get('setup_s', float('nan')):.1f} s, status {s['status']}", flush=True)
    except RuntimeError as e:
        print(f"benchmark_against.py: {e}", file=sys.stderr)
        return 1

    def med(label, key):
        return statistics.median(s.get(key, float("nan")) for s in runs[label])

    def total(label):
        return statistics.median(s.get("setup_s", float("nan")) + s["loop_s"] for s in runs[label])

    lines = ["| tree | particle-steps/s, each round [M] | wall s per simulated s, each round | median [M/s] "
             "| set-up, each round [s] | steps | particles at the end | walks (pair, continuity) | max density error "
             "| masses exact |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for label, root in trees:
        rs = runs[label]
        last = rs[-1]
        exact = all(m.get("exact", False) for m in last["final"].get("mass", {}).values())
        rates = " / ".join(f"{s['particle_steps_per_s'] / 1e6:.3f}" for s in rs)
        walls = " / ".join(f"{s['wall_s_per_simulated_s']:.1f}" for s in rs)
        setups = " / ".join(f"{s.get('setup_s', float('nan')):.1f}" for s in rs)
        extra = ", " + ", ".join(f"`{x}`" for x in args.this_sets) if label == "this tree" and args.this_sets else ""
        lines.append(f"| {label} ({checkout_commit(root)}{extra}) | {rates} | {walls} "
                     f"| {med(label, 'particle_steps_per_s') / 1e6:.3f} | {setups} | {last['steps']} "
                     f"| {last['n_particles']:,} "
                     f"| {last.get('pair_walk', '-')}, {last.get('continuity_walk', '-')} "
                     f"| {last['final'].get('max_density_error', float('nan')):.4g} | {'yes' if exact else 'no'} |")
    ratio = med("this tree", "particle_steps_per_s") / med("against", "particle_steps_per_s")
    machine = f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"
    command = "python scripts/benchmark_against.py " + " ".join(argv if argv is not None else sys.argv[1:])
    heading = ("two settings of this checkout side by side" if other == ROOT.resolve()
               else "side by side with another checkout")
    text = (f"## configs/{args.config}: {heading}\n\n"
            f"Command: `{command.strip()}` ({time.strftime('%Y-%m-%d %H:%M')}, {machine}, "
            f"{time.time() - started:.0f} s in all). The real CLI of each checkout with "
            f"{', '.join(f'`{s}`' for s in QUIET + sets)}"
            + (f" and, for this tree only, {', '.join(f'`{s}`' for s in args.this_sets)}" if args.this_sets else "")
            + f"; the checkouts take turns, {args.rounds} runs each "
            + ("from an empty kernel cache each (set-up and loop include compiling the kernels)"
               if args.cold else "after an untimed one each (the kernels load from the cache)")
            + "; the numbers are summary.json's (the stepping loop, and the set-up before it).\n\n"
            + "\n".join(lines)
            + f"\n\nThis tree against the other, median particle-steps per second: {ratio:.2f} x; median set-up "
              f"{med('this tree', 'setup_s'):.1f} against {med('against', 'setup_s'):.1f} s"
            + (f"; set-up and loop (the step kernel compiles at the first step) {total('this tree'):.1f} against "
               f"{total('against'):.1f} s" if args.cold else "") + ".\n")
    print(text)
    out = {"date": time.strftime("%Y-%m-%d %H:%M"), "machine": machine, "command": command,
           "config": args.config, "sets": sets, "this_sets": args.this_sets, "ratio": ratio, "cold": args.cold,
           "cli_runs": cli_runs,
           "trees": {label: {"path": str(root), "commit": checkout_commit(root)} for label, root in trees},
           "runs": {label: [{k: s.get(k) for k in ("particle_steps_per_s", "wall_s_per_simulated_s", "steps",
                                                   "n_particles", "status", "loop_s", "setup_s", "pair_walk",
                                                   "continuity_walk", "kernel_cache_files")} for s in rs]
                    for label, rs in runs.items()}}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f"benchmark_{section}.json").write_text(json.dumps(out, indent=2) + "\n")
    if not args.no_doc:
        from sph_taichi.analysis import write_doc_section

        write_doc_section(ROOT / "docs" / "benchmarks.md", section, text, "# Benchmarks\n")
    return 0


if __name__ == "__main__":
    from _common import run_main

    raise SystemExit(run_main(main))

"""Throughput of the solver on the dam break: particle-steps per second (all particles, walls
included, times steps over wall seconds), compile time, memory per particle, and wall seconds
per simulated second of the default scene.

    python scripts/benchmark_throughput.py                  # ~20k, ~80k, ~300k particles, f32 and f64
    python scripts/benchmark_throughput.py --sizes 10000,20000,80000,300000,1000000   # and the N scaling
    python scripts/benchmark_throughput.py --sizes 20000 --precisions f32 --steps 100
    python scripts/benchmark_throughput.py --sizes 80000 --precisions f32 --against /tmp/old-checkout

Each case runs in its own process (a fresh Taichi and a clean memory count). A first, untimed
pass over the cases (a few steps each; --no-warm skips it) fills Taichi's offline kernel cache, so
that the timed processes load their kernels rather than compile them: compiling a step kernel
leaves about 120 MB more in the resident set (LLVM's memory), which would otherwise count as
memory per particle in whichever case happened to compile (and the default dam break's wall
seconds per simulated second would include the compile). Its set-up and first step (where the
step kernel compiles, or loads from the cache) are the "compile + set-up" column, the timed
process's the "set-up" column.
Prints a table, saves docs/benchmark_throughput.json and writes the table into README.md between
the throughput markers. Run it on an otherwise idle machine: the numbers are wall-clock.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

A = 0.146  # column width of configs/dam_break.yaml
PEERS = ("On this machine the C++ code DualSPHysics (CPU, 2 threads, 2D dam break, ~21k particles, ~25 "
         "neighbours, one force evaluation per step) reaches about 2.1 million particle-steps/s and PySPH about "
         "2.0 million (reference figures for this machine; neither code was run for this table).")


def dx_for(n_target: int) -> float:
    """Spacing that gives about n_target particles (fluid + 3 wall layers) in the dam break."""
    lo, hi = 1e-4, 0.02
    from sph_taichi.config import load_scene
    from sph_taichi.params import derive

    def count(dx):
        scene = load_scene(ROOT / "configs" / "dam_break.yaml", [f"numerics.dx={dx}"], check_geometry=False)
        p = derive(scene)
        fluid = math.floor(A / dx + 1e-6) * math.floor(2 * A / dx + 1e-6)
        inner = round(0.584 / dx)
        wall = 4 * p.wall_layers * inner + 4 * p.wall_layers**2
        return fluid + wall

    for _ in range(40):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if count(mid) > n_target else (lo, mid)
    return round(math.sqrt(lo * hi), 7)


def rss_mb() -> float:
    """Peak resident set size of this process so far [MiB]."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def rss_now_mb() -> float:
    """Current resident set size [MiB] (Linux; the peak elsewhere)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except OSError:
        return rss_mb()


def one_case(dx: float, precision: str, steps: int, repeats: int, threads: int | None, jitter: float = 0.25) -> dict:
    """Runs inside a child process."""
    import numpy as np

    import sph_taichi  # noqa: F401
    from sph_taichi.config import load_scene
    from sph_taichi.runtime import init_taichi
    from sph_taichi.simulation import Simulation

    rt = init_taichi("cpu", precision, threads)
    scene = load_scene(ROOT / "configs" / "dam_break.yaml", [f"numerics.dx={dx}", f"numerics.precision={precision}"])
    base = rss_mb()
    base_now = rss_now_mb()
    t0 = time.perf_counter()
    sim = Simulation(scene)
    setup = time.perf_counter() - t0
    n = sim.n_initial
    solver = sim.solver

    def timed(warm: int) -> list[float]:
        """Particle-steps per second of `repeats` blocks of `steps` steps, after `warm` steps."""
        for _ in range(warm):
            dt, _ = solver.next_dt()
            solver.step(dt)
        out = []
        for _ in range(repeats):
            t1 = time.perf_counter()
            for _ in range(steps):
                dt, _ = solver.next_dt()
                solver.step(dt)
            out.append(n * steps / (time.perf_counter() - t1))
        return out

    t1 = time.perf_counter()  # the first step compiles the step kernel, or loads it from the cache
    dt, _ = solver.next_dt()
    solver.step(dt)
    first_step = time.perf_counter() - t1
    rates = timed(9)
    # memory is read before the neighbour count below, whose Python lists would dominate it
    peak = rss_mb()
    running = rss_now_mb() - base_now
    snap = sim.snapshot()
    # the same particles moved off the lattice (uniform, +-jitter dx, fixed seed): in a developed
    # flow whether a candidate is a neighbour is random, and the branch predictor no longer helps
    jittered = []
    if jitter > 0:
        from _common import jitter_fluid

        jitter_fluid(solver, jitter)
        jittered = timed(5)
    from scipy.spatial import cKDTree

    fluid = snap["kind"] == 0
    tree = cKDTree(snap["x"])
    counts = tree.query_ball_point(snap["x"][fluid], 2 * sim.params.h * (1 - 1e-9), return_length=True) - 1
    return {"dx": dx, "precision": precision, "particles": n, "capacity": solver.capacity,
            "setup_s": setup, "first_step_s": first_step, "rates": rates,
            "rate_median": float(np.median(rates)), "rate_best": max(rates),
            "rates_jittered": jittered, "jitter_dx": jitter,
            "rate_jittered_median": float(np.median(jittered)) if jittered else None,
            "neighbours_mean": float(counts.mean()), "h_over_dx": sim.params.h / sim.params.dx,
            "field_bytes_per_particle": solver.nbytes_per_particle(),
            "rss_peak_mb": peak, "rss_increment_mb": peak - base,
            "bytes_per_particle_rss": (peak - base) * 1024 * 1024 / n,
            "rss_running_mb": running, "bytes_per_particle_running": running * 2**20 / n,
            "threads": rt["threads"]}


def default_time_to_solution(t_sim: float, threads: int | None) -> dict:
    import sph_taichi  # noqa: F401
    from sph_taichi.config import load_scene
    from sph_taichi.runtime import init_taichi
    from sph_taichi.simulation import Simulation

    init_taichi("cpu", "f32", threads)
    scene = load_scene(ROOT / "configs" / "dam_break.yaml", [f"numerics.t_end={t_sim}"])
    sim = Simulation(scene)
    s = sim.run(progress=False)
    return {"t": s["t"], "loop_s": s["loop_s"], "steps": s["steps"], "particles": s["n_particles"],
            "wall_s_per_simulated_s": s["wall_s_per_simulated_s"], "particle_steps_per_s": s["particle_steps_per_s"]}


def child(args) -> int:
    if args.child == "case":
        out = one_case(args.dx, args.precision, args.steps, args.repeats, args.threads, args.jitter)
    else:
        out = default_time_to_solution(args.t_sim, args.threads)
    print("RESULT " + json.dumps(out))
    return 0


def run_child(extra: list[str], tree: Path | None = None) -> dict:
    """One child process of this script, or of the same script in another checkout ``tree``."""
    root = Path(tree).resolve() if tree else ROOT
    proc = subprocess.run([sys.executable, str(root / "scripts" / Path(__file__).name), *extra],
                          capture_output=True, text=True, cwd=root)
    for line in proc.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    raise RuntimeError(f"benchmark child failed:\n{proc.stdout}\n{proc.stderr}")


def scaling(results: list[dict]) -> dict:
    """Least-squares exponent b of wall seconds per step ~ N^b, per precision (three sizes or more)."""
    import numpy as np

    out = {}
    for prec in dict.fromkeys(r["precision"] for r in results):
        rs = [r for r in results if r["precision"] == prec]
        if len(rs) >= 3:
            n = np.array([r["particles"] for r in rs], float)
            cost = n / np.array([r["rate_median"] for r in rs])
            b = float(np.polyfit(np.log(n), np.log(cost), 1)[0])
            out[prec] = (b, int(n.min()), int(n.max()))
    return out


def marginal_memory(results: list[dict]) -> dict:
    """Bytes per particle as the slope of the running RSS increment against N, per precision (two
    sizes or more): the constant part (Taichi's runtime and compiled kernels) drops out."""
    import numpy as np

    out = {}
    for prec in dict.fromkeys(r["precision"] for r in results):
        rs = [r for r in results if r["precision"] == prec and "rss_running_mb" in r]
        if len(rs) >= 2:
            n = np.array([r["particles"] for r in rs], float)
            mem = np.array([r["rss_running_mb"] for r in rs]) * 2**20
            slope, const = np.polyfit(n, mem, 1)
            out[prec] = (float(slope), float(const) / 2**20)
    return out


def table(results: list[dict], tts: dict | None) -> str:
    lines = ["| particles | precision | particle-steps/s (median, best) | jittered lattice (median) | compile + set-up "
             "| set-up | neighbours | field bytes/particle | peak RSS increment/particle "
             "| running RSS increment/particle |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        jit = f"{r['rate_jittered_median'] / 1e6:.2f} M" if r.get("rate_jittered_median") else "-"
        # set-up and first step: compiling or loading the kernels (the first pass's, where it ran, met
        # the cache as it was; the timed process's found the kernels there)
        start = r["setup_s"] + r.get("first_step_s", 0.0)
        first = f"{r['first_setup_s']:.1f} s" if r.get("first_setup_s") is not None else f"{start:.1f} s"
        lines.append(f"| {r['particles']:,} | {r['precision']} | {r['rate_median'] / 1e6:.2f} M, {r['rate_best'] / 1e6:.2f} M "
                     f"| {jit} | {first} "
                     f"| {start:.1f} s | {r['neighbours_mean']:.1f} | {r['field_bytes_per_particle']} B "
                     f"| {r['bytes_per_particle_rss']:.0f} B "
                     f"| {r.get('bytes_per_particle_running', float('nan')):.0f} B |")
    text = "\n".join(lines) + "\n"
    fits = scaling(results)
    if fits:
        text += ("\nCost of a step against the particle count N, fitted as wall seconds per step ~ N^b over "
                 + "; ".join(f"{prec}: b = {b:.3f} (N = {lo:,} to {hi:,})" for prec, (b, lo, hi) in fits.items())
                 + " (b = 1: linear).\n")
    mem = marginal_memory(results)
    if mem:
        text += ("\nMemory per particle as the slope of the running RSS increment (after set-up and the timed "
                 "steps) against N: " + "; ".join(f"{prec}: {b:.0f} B/particle, plus a constant {c:.0f} MiB"
                                                   for prec, (b, c) in mem.items())
                 + ". The peak column also counts the set-up's temporary arrays (scene build in float64).\n")
    if tts:
        text += (f"\nDefault dam break (`configs/dam_break.yaml`, {tts['particles']:,} particles, f32): "
                 f"{tts['wall_s_per_simulated_s']:.0f} wall seconds per simulated second "
                 f"({tts['steps']} steps for {tts['t']:g} s, {tts['particle_steps_per_s'] / 1e6:.2f} M particle-steps/s).\n")
    return text


def against(args, tree: Path, cases, threads: list[str], common: list[str]) -> int:
    """The cases of this tree and of another checkout side by side: their child processes take
    turns, --rounds times per case, after an untimed pass of each that fills the kernel cache."""
    from _common import checkout_commit

    tree = tree.resolve()
    trees = [("against", tree), ("this tree", ROOT)]
    for n, dx, prec in cases:
        for _, root in trees:
            run_child(["--child", "case", "--dx", str(dx), "--precision", prec, "--steps", "1", "--repeats", "1",
                       "--jitter", "0", *threads], root)
    rows = []
    for n, dx, prec in cases:
        got = {label: [] for label, _ in trees}
        for _ in range(args.rounds):
            for label, root in trees:
                r = run_child(["--child", "case", "--dx", str(dx), "--precision", prec, *common], root)
                got[label].append(r)
                print(f"{r['particles']:>8} {prec} {label}: {r['rate_median'] / 1e6:.2f} M lattice, "
                      f"{(r.get('rate_jittered_median') or 0) / 1e6:.2f} M jittered", flush=True)
        rows.append({"particles": got["this tree"][0]["particles"], "precision": prec, "runs": got})

    def med(rs, key):
        import statistics

        vals = [r[key] for r in rs if r.get(key)]
        return statistics.median(vals) if vals else float("nan")

    lines = ["| particles | precision | tree | lattice, each round [M/s] | jittered, each round [M/s] "
             "| median lattice / jittered [M/s] | field bytes/particle |", "|---|---|---|---|---|---|---|"]
    for row in rows:
        for label, root in trees:
            rs = row["runs"][label]
            name = f"{label} ({checkout_commit(root)})"
            lattice = " / ".join(f"{r['rate_median'] / 1e6:.2f}" for r in rs)
            jittered = " / ".join(f"{(r.get('rate_jittered_median') or 0) / 1e6:.2f}" for r in rs)
            lines.append(f"| {row['particles']:,} | {row['precision']} | {name} | {lattice} | {jittered} "
                         f"| {med(rs, 'rate_median') / 1e6:.2f} / {med(rs, 'rate_jittered_median') / 1e6:.2f} "
                         f"| {rs[0]['field_bytes_per_particle']} B |")
        a, b = row["runs"]["against"], row["runs"]["this tree"]
        row["ratio_lattice"] = med(b, "rate_median") / med(a, "rate_median")
        row["ratio_jittered"] = med(b, "rate_jittered_median") / med(a, "rate_jittered_median")
    machine = f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"
    command = "python scripts/benchmark_throughput.py " + " ".join(sys.argv[1:])
    text = ("\n".join(lines) + "\n\nThis tree against the other, median rates: "
            + "; ".join(f"{r['particles']:,} {r['precision']}: {r['ratio_lattice']:.2f} x on the lattice, "
                        f"{r['ratio_jittered']:.2f} x jittered" for r in rows)
            + f".\n\nMeasured {time.strftime('%Y-%m-%d %H:%M')} on {machine} by `{command}`: each case's child "
              "processes of the two checkouts (each its own code and configs/dam_break.yaml) take turns, "
              f"{args.rounds} rounds, {args.steps} steps x {args.repeats} repeats each.\n")
    print(text)
    Path(args.out).mkdir(parents=True, exist_ok=True)
    (Path(args.out) / "benchmark_throughput_against.json").write_text(json.dumps(
        {"date": time.strftime("%Y-%m-%d %H:%M"), "machine": machine, "command": command,
         "trees": {label: {"path": str(root), "commit": checkout_commit(root)} for label, root in trees}, "rows": rows},
        indent=2) + "\n")
    if not args.no_doc:
        from sph_taichi.analysis import write_doc_section

        write_doc_section(ROOT / "docs" / "benchmarks.md", "throughput_against",
                          "## Throughput side by side with another checkout\n\n" + text, "# Benchmarks\n")
    return 0


def h_text(results) -> str:
    """The h/dx of the sized runs, as the config gave it (one value, or all of them if they differ)."""
    return " / ".join(f"{h:g}" for h in sorted({round(r["h_over_dx"], 6) for r in results})) or "?"


def _precisions(text: str) -> str:
    if any(p not in ("f32", "f64") for p in text.split(",")):
        raise argparse.ArgumentTypeError(f"comma-separated f32 and f64, got {text!r}")
    return text


def main(argv=None) -> int:
    from _common import number_list

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="20000,80000,300000", type=number_list(int, 1))
    ap.add_argument("--precisions", default="f32,f64", type=_precisions)
    from _common import positive
    ap.add_argument("--steps", type=positive(int), default=60)
    ap.add_argument("--repeats", type=positive(int), default=5)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--tts", type=positive(float, zero=True), default=1.0,
                    help="simulated seconds of the default dam break (default 1, its whole run: the first 0.1 s "
                    "costs more a step than the rest; 0: skip)")
    ap.add_argument("--jitter", type=float, default=0.25,
                    help="also time the particles moved off the lattice by up to this many dx (0: skip)")
    ap.add_argument("--no-readme", action="store_true",
                    help="leave README.md alone (without it the run rewrites the README's throughput table)")
    from _common import out_folder
    ap.add_argument("--out", type=out_folder, default=ROOT / "docs", help="folder of benchmark_throughput.json")
    ap.add_argument("--no-warm", action="store_true",
                    help="skip the untimed first pass that fills the kernel cache (then a case that compiles "
                         "counts the compiler's memory as its own)")
    ap.add_argument("--against", type=Path, default=None, metavar="TREE",
                    help="time the cases side by side with the same script of another checkout (no README, "
                         "no --tts; writes docs/benchmark_throughput_against.json and a benchmarks.md section)")
    ap.add_argument("--rounds", type=positive(int), default=2, help="with --against: turns per case and tree")
    ap.add_argument("--no-doc", action="store_true", help="with --against: leave docs/benchmarks.md alone")
    ap.add_argument("--child", choices=["case", "tts"], help=argparse.SUPPRESS)
    ap.add_argument("--dx", type=float, help=argparse.SUPPRESS)
    ap.add_argument("--precision", help=argparse.SUPPRESS)
    ap.add_argument("--t-sim", type=float, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        return child(args)
    threads = ["--threads", str(args.threads)] if args.threads else []
    common = ["--steps", str(args.steps), "--repeats", str(args.repeats), "--jitter", str(args.jitter), *threads]
    results = []
    cases = [(n, dx_for(n), prec) for n in [int(s) for s in args.sizes.split(",")]
             for prec in args.precisions.split(",")]
    if args.against is not None:
        return against(args, args.against, cases, threads, common)
    first_setup = {}
    if not args.no_warm:  # untimed: a few steps of each case, so that the timed ones load their kernels
        for n, dx, prec in cases:
            r = run_child(["--child", "case", "--dx", str(dx), "--precision", prec,
                           "--steps", "1", "--repeats", "1", "--jitter", "0", *threads])
            first_setup[(n, prec)] = r["setup_s"] + r["first_step_s"]
            print(f"{r['particles']:>8} {prec}: kernels in the cache (set-up and first step "
                  f"{first_setup[(n, prec)]:.1f} s)", flush=True)
    for n, dx, prec in cases:
        r = run_child(["--child", "case", "--dx", str(dx), "--precision", prec, *common])
        r["target"] = n
        r["first_setup_s"] = first_setup.get((n, prec))
        results.append(r)
        print(f"{r['particles']:>8} {prec}: {r['rate_median'] / 1e6:.2f} M particle-steps/s (best "
              f"{r['rate_best'] / 1e6:.2f}), set-up {r['setup_s']:.1f} s, {r['neighbours_mean']:.1f} neighbours, "
              f"{r['field_bytes_per_particle']} B/particle in fields, {r['bytes_per_particle_rss']:.0f} B RSS",
              flush=True)
    tts = None
    if args.tts > 0:
        if not args.no_warm:  # the default scene's kernels into the cache too, so that tts loads them
            run_child(["--child", "tts", "--t-sim", str(min(args.tts, 0.002)), *threads])
        tts = run_child(["--child", "tts", "--t-sim", str(args.tts), *threads])
    machine = f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"
    out = {"date": time.strftime("%Y-%m-%d %H:%M"), "machine": machine, "results": results, "default": tts,
           "scaling_exponent": {k: v[0] for k, v in scaling(results).items()},
           "marginal_bytes_per_particle": {k: v[0] for k, v in marginal_memory(results).items()},
           "warm_cache": not args.no_warm,
           "command": "python scripts/benchmark_throughput.py " + " ".join(argv or sys.argv[1:])}
    Path(args.out).mkdir(parents=True, exist_ok=True)
    (Path(args.out) / "benchmark_throughput.json").write_text(json.dumps(out, indent=2) + "\n")
    from sph_taichi.config import load_scene

    num = load_scene(ROOT / "configs" / "dam_break.yaml", check_geometry=False).numerics
    walks = ("two neighbour walks (continuity at the step's midpoints, then momentum, each pair once with the "
             "default runtime.pair_walk auto)" if num.integrator == "midpoint" else
             "one neighbour walk for the continuity and momentum sums (numerics.integrator verlet, each pair once)")
    text = table(results, tts)
    text += (f"\nMeasured {out['date']} on {machine} (CPU backend, all cores) by `{out['command'].strip()}`; "
             f"h/dx = {h_text(results)} (configs/dam_break.yaml), "
             f"cells 2h + {num.link_cell_skin:g}h (the config's), one step = {walks} and the wall pass. "
             f"The first rate is the dam break's first steps, particles still on their lattice; the jittered "
             f"one moves every fluid particle by up to {args.jitter:g} dx first, as in a developed flow, where "
             f"the neighbour tests no longer follow a pattern the processor can predict. "
             f"{PEERS}\n")
    print(text)
    if not args.no_readme:
        readme = ROOT / "README.md"
        t = readme.read_text()
        b, e = "<!-- throughput:begin -->", "<!-- throughput:end -->"
        if b in t and e in t:
            head, rest = t.split(b, 1)
            _, tail = rest.split(e, 1)
            readme.write_text(f"{head}{b}\n{text}{e}{tail}")
    return 0


if __name__ == "__main__":
    from _common import run_main

    raise SystemExit(run_main(main))

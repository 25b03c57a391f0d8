"""The dam break at several h/dx, for the cubic spline and Wendland C2: the front's error and the pairing.

    python scripts/benchmark_h_over_dx.py                          # h/dx 1.1 1.2 1.3 1.5, a/dx 10 20 40 73
    python scripts/benchmark_h_over_dx.py --h 1.2 1.3 --res 10 --pairing-res 10 --out /tmp/h
    python scripts/benchmark_h_over_dx.py --pairing-config dam_break_obstacle.yaml --h 1.2 1.3   # pairing only

Two parts, each run a process of its own with one Taichi thread, one at a time, as in scripts/benchmark.py:

- The matrix's dam break (paper/<kernel>/f32, t_end = 0.3 s) at each h/dx and a/dx: run time, steps, the
  front against Martin and Moyce (best time shift) and against the converged front of
  docs/dam_break_reference.json (error_ref), and how many particle spacings it trails that front.
- The particles' spacing at a/dx = --pairing-res (the config's 73 by default) to t = 0.3 s: at each
  0.1 s the share of the water particles whose nearest other water particle is within 0.5 dx (pairs
  that the kernel's pressure gradient fails to push apart: the pairing instability) and the first
  percentile of the nearest spacing.

Writes the `h_over_dx` section of docs/benchmarks.md, docs/benchmark_h_over_dx.json and
docs/images/benchmark_h_over_dx.png; with --set (a control: the same runs with other settings) the
`h_over_dx_set` section and files of that name.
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

KERNELS = ("cubic_spline", "wendland_c2")
CLOSE = 0.5  # dx: a water particle with another this close is counted as paired
PAIRING_TIMES = (0.1, 0.2, 0.3)


def config_h_over_dx() -> float:
    from sph_taichi.config import load_scene

    return float(load_scene(ROOT / "configs" / "dam_break.yaml", []).numerics.h_over_dx)


def specs(hs, kernels, resolutions, overrides=()) -> list[dict]:
    """The matrix's dam-break runs with the shipped momentum form in f32, for each kernel, at each h/dx
    (``overrides``: config overrides of every run, e.g. a control with another artificial viscosity)."""
    import benchmark

    base = [s for s in benchmark.plan(["dam_break"], False, ["cpu"])
            if s["momentum"] == benchmark.SHIPPED_MOMENTUM["dam_break"] and s["precision"] == "f32"
            and s["kernel"] in kernels and s["res"] in resolutions]
    ship = config_h_over_dx()
    return [{**s, "h_over_dx": h, "default": s["default"] and abs(h - ship) < 1e-9 and not overrides,
             "overrides": list(overrides)} for h in hs for s in base]


def spacing_stats(snap: dict, dx: float, phase: int | None = None) -> dict:
    """Share of the fluid particles (of ``phase`` only, if given) with another of them within CLOSE dx, and
    the 1st percentile and median of the nearest spacing over dx (spacings beyond dx count as dx: the
    search looks one cell of dx around)."""
    import numpy as np

    from sph_taichi.analysis import nearest_neighbours
    from sph_taichi.state import FLUID

    keep = snap["kind"] == FLUID
    if phase is not None:
        keep &= snap["phase"] == phase
    x = snap["x"][keep]
    dist, _ = nearest_neighbours(x, dx)
    s = np.minimum(dist / dx, 1.0)
    return {"close": float(np.mean(s < CLOSE)), "p1": float(np.percentile(s, 1)), "median": float(np.median(s))}


def scene_sets(spec: dict) -> list[str]:
    """The overrides of a pairing run in another shipped scene (no run folder, so nothing is written)."""
    return [*spec["overrides"], f"numerics.h_over_dx={spec['h_over_dx']!r}", f"numerics.kernel={spec['kernel']}",
            f"numerics.t_end={PAIRING_TIMES[-1]!r}", "runtime.threads=1", f"output.interval={PAIRING_TIMES[0]!r}"]


def pairing_run(spec: dict) -> dict:
    """One run to the last of PAIRING_TIMES with the spacing statistics at each of them."""
    import sph_taichi  # noqa: F401  (quiet Taichi start-up)

    import benchmark
    from sph_taichi.config import load_scene
    from sph_taichi.simulation import Simulation

    spec = {**spec, "t_end": PAIRING_TIMES[-1]}
    if spec.get("config"):  # another shipped scene: its own dx, momentum form and precision
        scene = load_scene(ROOT / "configs" / spec["config"], scene_sets(spec))
    else:
        scene = load_scene(ROOT / "configs" / "dam_break.yaml",
                           benchmark.common_overrides(spec) + [f"output.interval={PAIRING_TIMES[0]!r}"])
    sim = Simulation(scene)
    rho0 = [ph.rho0 for ph in sim.params.phases]
    heavy = rho0.index(max(rho0)) if len(rho0) > 1 else None  # the water of a two-phase scene
    seen = []

    def observe(sim, snap):
        seen.append({"t": round(sim.t, 6), **spacing_stats(snap, sim.params.dx, heavy)})

    summary = sim.run(progress=False, observers=(observe,))
    return {**spec, "status": summary["status"], "steps": summary["steps"], "spacing": seen}


def run_label(r: dict) -> str:
    return f"{'cubic' if r['kernel'] == 'cubic_spline' else 'wendland'}, h = {r['h_over_dx']:g} dx"


def figure(rows, pairs, out: Path, name: str) -> str:
    from _common import plt, save_benchmark_figure

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for key in sorted({(r["kernel"], r["h_over_dx"]) for r in rows}):
        sel = sorted((r for r in rows if (r["kernel"], r["h_over_dx"]) == key and r["status"] == "ok"),
                     key=lambda r: r["res"])
        style = "-o" if key[0] == "cubic_spline" else "--s"
        ax1.loglog([r["res"] for r in sel], [100 * r["error_ref"] for r in sel], style, label=run_label(sel[0]) if sel
                   else str(key))
    ax1.set_xlabel("a/dx")
    ax1.set_ylabel("error_ref [%]")
    ax1.set_title("front against the converged front")
    ax1.legend(fontsize=7)
    for p in pairs:
        style = "-o" if p["kernel"] == "cubic_spline" else "--s"
        ax2.plot([0.0] + [s["t"] for s in p["spacing"]], [0.0] + [100 * s["close"] for s in p["spacing"]], style,
                 label=run_label(p))
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel(f"water with a neighbour within {CLOSE:g} dx [%]")
    ax2.set_title(f"pairing at a/dx = {pairs[0]['res']:g}" if pairs else "pairing")
    ax2.legend(fontsize=7)
    fig.tight_layout()
    return save_benchmark_figure(fig, out, name)


def pairing_table(pairs) -> str:
    from _common import markdown_table

    times = [s["t"] for s in pairs[0]["spacing"] if s["t"] > 0] if pairs else []  # t = 0: the lattice
    return markdown_table(
        ["kernel, h/dx", "status"] + [f"within {CLOSE:g} dx, t = {t:g} s" for t in times]
        + [f"1st percentile of the spacing, t = {t:g} s [dx]" for t in times],
        [[run_label(p) + (" (shipped)" if p["default"] else ""), p["status"]]
         + [f"{100 * s['close']:.1f} %" for s in p["spacing"] if s["t"] > 0]
         + [f"{s['p1']:.2f}" for s in p["spacing"] if s["t"] > 0]
         for p in pairs])


def pairing_only(args, argv) -> int:
    """The pairing part in another shipped scene (--pairing-config), written to section h_over_dx_<name>."""
    from _common import load_average, save_benchmark, short_machine
    from sph_taichi.config import load_scene

    path = ROOT / "configs" / args.pairing_config
    if not path.is_file():
        print(f"benchmark_h_over_dx.py: --pairing-config {args.pairing_config!r} is not a file in configs/",
              file=sys.stderr)
        return 2
    from sph_taichi.config.loader import ConfigError

    try:
        base = load_scene(path, list(args.overrides)).numerics
        todo = [{"config": args.pairing_config, "kernel": k, "h_over_dx": h, "overrides": list(args.overrides),
                 "default": k == base.kernel and abs(h - base.h_over_dx) < 1e-9 and not args.overrides}
                for h in args.h for k in args.kernels]
        for spec in todo:  # every run's scene checked here, before any process starts
            load_scene(path, scene_sets(spec))
    except ConfigError as exc:
        print(f"benchmark_h_over_dx.py: {exc}", file=sys.stderr)
        return 2
    started = time.time()
    load_start = load_average()
    with mp.get_context("spawn").Pool(args.jobs, maxtasksperchild=1) as pool:
        pairs = []
        for rec in pool.imap(pairing_run, todo):
            pairs.append(rec)
            print(f"pairing, {run_label(rec)}: " + ", ".join(f"t = {s['t']:g} s {100 * s['close']:.1f} %"
                                                            for s in rec["spacing"]), flush=True)
    pairs.sort(key=lambda r: (r["kernel"], r["h_over_dx"]))
    name = "h_over_dx_" + Path(args.pairing_config).stem
    with_sets = (" with " + ", ".join(f"`{o}`" for o in args.overrides)) if args.overrides else ""
    text = f"""## The smoothing length: the pairing in configs/{args.pairing_config}

Command: `python scripts/benchmark_h_over_dx.py {' '.join(argv if argv is not None else sys.argv[1:])}`
({time.strftime('%Y-%m-%d %H:%M')}, {short_machine()}, load average {load_start:.1f} at the start and
{load_average():.1f} at the end, {time.time() - started:.0f} s in all, {args.jobs} run(s) at a time).
`configs/{args.pairing_config}` at its own dx ({base.dx:g} m) and options{with_sets}, at each h/dx and kernel, to
t = {PAIRING_TIMES[-1]:g} s, one Taichi thread: the share of the water particles whose nearest other water
particle is within {CLOSE:g} dx, and the first percentile of that nearest spacing (1 on the initial lattice).

{pairing_table(pairs)}
"""
    save_benchmark(Path(args.out), name, short_machine(), {"pairing": pairs, "overrides": args.overrides}, text)
    return 0


def main(argv=None) -> int:
    import benchmark
    from _common import load_average, markdown_table, save_benchmark, short_machine

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--h", type=float, nargs="+", default=[1.1, 1.2, 1.3, 1.5], help="h/dx values")
    ap.add_argument("--kernels", nargs="+", choices=KERNELS, default=list(KERNELS))
    ap.add_argument("--res", type=float, nargs="+", default=[10, 20, 40, 73], help="a/dx of the front runs")
    ap.add_argument("--pairing-res", type=float, default=73, help="a/dx of the pairing runs (one of the matrix's)")
    ap.add_argument("--jobs", type=int, default=1, help="runs at a time (one Taichi thread each)")
    from _common import out_folder
    ap.add_argument("--out", type=out_folder, default=ROOT / "docs", help="folder of benchmarks.md and the JSON")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="a config override for every run (repeatable), e.g. numerics.artificial_viscosity=0.0185")
    ap.add_argument("--pairing-config", default=None, metavar="NAME.yaml",
                    help="only the pairing part, in this shipped scene at its own dx and options (section "
                         "h_over_dx_<name>); the water of a two-phase scene is its heaviest phase")
    args = ap.parse_args(argv)
    if any(h <= 0 for h in args.h):
        print(f"benchmark_h_over_dx.py: --h must be positive, got {args.h}", file=sys.stderr)
        return 2
    bad = [o for o in args.overrides if "=" not in o]
    if bad:
        print(f"benchmark_h_over_dx.py: --set takes KEY=VALUE, got {bad[0]!r}", file=sys.stderr)
        return 2
    if args.pairing_config:
        return pairing_only(args, argv)
    todo = specs(args.h, args.kernels, args.res, args.overrides)
    pair_todo = specs(args.h, args.kernels, [args.pairing_res], args.overrides)
    if not todo or not pair_todo:
        print(f"benchmark_h_over_dx.py: the matrix's dam break has no resolution among --res {args.res} "
              f"or --pairing-res {args.pairing_res}", file=sys.stderr)
        return 2
    out = Path(args.out)
    ref = benchmark.load_reference(out)
    started = time.time()
    load_start = load_average()
    pairs = []
    with mp.get_context("spawn").Pool(args.jobs, maxtasksperchild=1) as pool:
        rows = benchmark.run_fronts(
            pool, todo, ref, lambda rec: f"a/dx = {rec['res']:g}, {run_label(rec)}: {rec['status']}, "
            f"{rec.get('run_s', 0):.1f} s, error {benchmark.fmt(rec['error'])}, "
            f"error_ref {benchmark.fmt(rec['error_ref'])}")
        for rec in pool.imap(pairing_run, pair_todo):
            pairs.append(rec)
            print(f"pairing, {run_label(rec)}: " + ", ".join(f"t = {s['t']:g} s {100 * s['close']:.1f} %"
                                                            for s in rec["spacing"]), flush=True)
    for r in rows:  # the front histories are long: the JSON keeps what the tables show
        r.pop("front_T", None)
        r.pop("front_Z", None)
    rows.sort(key=lambda r: (r["res"], r["kernel"], r["h_over_dx"]))
    ship = config_h_over_dx()
    mark = lambda r: " (shipped)" if r["default"] else ""  # noqa: E731
    front_table = markdown_table(
        ["a/dx", "kernel, h/dx", "status", "steps", "run [s]", "error (Martin and Moyce, best shift)", "error_ref",
         "mean lag behind the reference [dx]"],
        [[f"{r['res']:g}", run_label(r) + mark(r), r["status"], f"{r.get('steps', 0):,}",
          benchmark.fmt(r.get("run_s"), ".2f"), benchmark.fmt(r["error"]), benchmark.fmt(r["error_ref"]),
          f"{r['lag_dx']:+.2f}"] for r in rows])
    pairs.sort(key=lambda r: (r["kernel"], r["h_over_dx"]))
    pair_table = pairing_table(pairs)
    name = "h_over_dx_set" if args.overrides else "h_over_dx"  # a control run keeps the plain study's section
    image = figure(rows, pairs, out, name)
    where = (f"the reference front of `{benchmark.REF_FILE}` (a/dx = {ref['res']:g}, made with "
             f"{benchmark.walls_text(ref)})") if ref is not None else "no reference front (error_ref is nan)"
    with_sets = (" with " + ", ".join(f"`{o}`" for o in args.overrides)) if args.overrides else ""
    text = f"""## The smoothing length: h/dx against the front's error and the pairing (dam break)

Command: `python scripts/benchmark_h_over_dx.py {' '.join(argv if argv is not None else sys.argv[1:])}`
({time.strftime('%Y-%m-%d %H:%M')}, {short_machine()}, load average {load_start:.1f} at the start and
{load_average():.1f} at the end, {time.time() - started:.0f} s in all, {args.jobs} run(s) at a time).
`configs/dam_break.yaml` (h/dx = {ship:g} as shipped) with the matrix's dam break (the paper's momentum form,
f32, t_end = 0.3 s) at each h/dx{with_sets}, each run a process of its own, one Taichi thread; error_ref against
{where}.
run: the time loop after its first output interval (as in the matrix). The lag is the mean over the
reference's times of (Z - Z_ref) a/dx: negative behind it.

{front_table}

The water's spacing at a/dx = {args.pairing_res:g} (the same runs to t = {PAIRING_TIMES[-1]:g} s, outputs every
{PAIRING_TIMES[0]:g} s): the share of the water particles whose nearest other water particle is within
{CLOSE:g} dx, and the first percentile of that nearest spacing (1 on the initial lattice).

{pair_table}

![h/dx against the front's error and the pairing]({image})
"""
    save_benchmark(out, name, short_machine(), {"fronts": rows, "pairing": pairs, "overrides": args.overrides}, text)
    return 0


if __name__ == "__main__":
    from _common import run_main

    raise SystemExit(run_main(main))

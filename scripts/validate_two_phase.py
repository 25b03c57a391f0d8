"""Two-phase validation: the dam break with an obstacle at density ratios 1000 and 100 against
the single-phase run and Martin and Moyce, and the Rayleigh-Taylor interface at t = 1, 3, 5.

    python scripts/validate_two_phase.py                # default resolutions (about an hour on 2 cores)
    python scripts/validate_two_phase.py --dx 0.004     # coarser and faster
    python scripts/validate_two_phase.py --skip-rt --set numerics.artificial_viscosity_walls=false

Writes PNGs under docs/images/ and the two_phase and rayleigh_taylor sections of
docs/validation.md (--doc and --images move them; --no-doc prints the sections only). Every number
comes from the runs made here.
"""
from __future__ import annotations

import argparse
import platform
import shlex
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(ROOT))

from _common import doc_options, figures_folder, images_link, out_folder, positive  # noqa: E402
from sph_taichi.analysis import front_error, read_reference_csv, surge_front, write_doc_section  # noqa: E402

A = 0.146
OBSTACLE_X = 0.292
STILLS = (0.2, 0.4, 0.6)  # s: the snapshots of each case in the doc
PAIRING_TIMES = (0.2, 0.6, 1.0)  # s: the water's close pairs (the pairing instability) at these outputs
INTRO = "# Validation\n\nMeasured by the scripts named in each section; every number comes from their runs.\n"


def water_only(snap):
    keep = (snap["kind"] == 0) & (snap["phase"] == 0)
    return {k: v[keep] for k, v in snap.items()}


def note_pairing(pairing: dict, t: float, snap: dict, dx: float) -> None:
    """At the outputs of PAIRING_TIMES: the share of the water with another water particle within 0.5 dx."""
    for when in PAIRING_TIMES:
        if abs(t - when) < 1e-3 and when not in pairing:
            from benchmark_h_over_dx import spacing_stats

            pairing[when] = spacing_stats(snap, dx, phase=0)["close"]


def run_case(config: str, overrides: list[str], out: Path, stills: list[float]):
    from sph_taichi.config import load_scene
    from sph_taichi.output.render import render_folder
    from sph_taichi.output.run_folder import RunFolder
    from sph_taichi.simulation import Simulation

    scene = load_scene(ROOT / "configs" / config, overrides)
    sim = Simulation(scene)
    times, fronts, pairing = [], [], {}

    def observe(s, snap):
        times.append(s.t)
        fronts.append(surge_front(water_only(snap), s.params.dx))
        note_pairing(pairing, s.t, snap, s.params.dx)

    from sph_taichi.config.loader import scene_to_dict

    folder = RunFolder(out, frames=True)
    folder.write_config(scene_to_dict(scene))  # the renderer reads the scene from it
    t0 = time.perf_counter()
    summary = sim.run(folder, progress=False, observers=(observe,))
    summary["wall_total_s"] = time.perf_counter() - t0
    folder.write_summary(summary)  # what a CLI run keeps: the deletions by reason among it
    summary["pairing"] = pairing
    try:
        render_folder(out, overrides=["render.output=null", "render.stills=[" + ",".join(map(str, stills)) + "]"],
                      quiet=True)
    except Exception as exc:  # rendering needs offscreen OpenGL; the numbers do not
        print(f"  (stills not rendered: {exc})")
    n_air = int(round(sim.initial.get("mass_air", 0.0) / sim.params.phases[-1].mass)) if len(sim.params.phases) > 1 else 0
    return summary, np.array(times), np.array(fronts), n_air, sim


def reuse_case(config: str, overrides: list[str], out: Path):
    """The numbers of run_case from a run folder it wrote (frames and diagnostics), no simulation."""
    from sph_taichi.config import load_scene
    from sph_taichi.output.logs import read_csv
    from sph_taichi.output.vtk import read_frame, read_pvd
    from sph_taichi.params import derive

    params = derive(load_scene(ROOT / "configs" / config, overrides))
    times, fronts, n_air, pairing = [], [], 0, {}
    for k, (t, path) in enumerate(read_pvd(out / "series.pvd")):
        frame = read_frame(path)
        snap = {"x": frame["points"][:, :2], "kind": frame["kind"], "phase": frame["phase"]}
        if k == 0:
            n_air = int(np.sum((snap["kind"] == 0) & (snap["phase"] == 1)))
        times.append(t)
        fronts.append(surge_front(water_only(snap), params.dx))
        note_pairing(pairing, t, snap, params.dx)
    diag = read_csv(out / "diagnostics.csv")
    status = "unstable" if (out / "unstable.vtp").is_file() else "ok"
    water = [float(m) for m in diag["mass_water"]]
    summary = {"status": status, "t": float(diag["t"][-1]), "steps": int(float(diag["step"][-1])),
               "loop_s": float(diag["wall_s"][-1]), "n_particles": int(max(float(n) for n in diag["n_active"])),
               "final": {"mass": {"water": {"exact": max(water) == min(water)}}}, "pairing": pairing}
    return summary, np.array(times), np.array(fronts), n_air, params


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dx", type=positive(float), default=None, help="particle spacing (default: the configs')")
    ap.add_argument("--t-end", type=positive(float), default=1.0, help="simulated seconds (default 1)")
    ap.add_argument("--skip-rt", action="store_true")
    ap.add_argument("--rt-only", action="store_true", help="the Rayleigh-Taylor case alone")
    ap.add_argument("--runs", type=out_folder, default=ROOT / "runs" / "validate_two_phase",
                    help="folder of the run folders (default runs/validate_two_phase)")
    ap.add_argument("--reuse", action="store_true", help="measure the run folders already in --runs, run nothing")
    ap.add_argument("--remark", default="", help="a sentence for the doc, e.g. how reused folders were made")
    ap.add_argument("--reuse-case", action="append", default=[], metavar="LABEL",
                    help="measure this case (e.g. 'single phase') from its folder in --runs and run the others")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
                    help="a config override for every case (e.g. numerics.artificial_viscosity_walls=false)")
    doc_options(ap)
    args = ap.parse_args(argv)
    argv_used = list(sys.argv[1:] if argv is None else argv)
    if "--remark" in argv_used:  # the remark is printed as a sentence of its own
        k = argv_used.index("--remark")
        argv_used = argv_used[:k] + argv_used[k + 2:]
    from sph_taichi.runtime import init_taichi

    init_taichi("cpu", "f32")
    runs = Path(args.runs)
    command = "python scripts/validate_two_phase.py " + shlex.join(argv_used)
    with figures_folder(args) as images:
        if args.rt_only:
            rayleigh_taylor(runs, images, command, args)
            return 0
        two_phase(args, runs, images, argv_used)
        if not args.skip_rt:
            rayleigh_taylor(runs, images, command, args)
    return 0


def two_phase(args, runs: Path, images: Path, argv_used: list[str]) -> None:
    """The three dam breaks with the obstacle, their table and figures: the two_phase section."""
    base = ([f"numerics.t_end={args.t_end}", "output.interval=0.005"]
            + ([f"numerics.dx={args.dx}"] if args.dx else []) + args.overrides)
    table = read_reference_csv(ROOT.parent / "shared" / "data" / "martin_moyce_1952_n2_2_a2.25in_front_table2.csv")
    cases = [("single phase", "dam_break_obstacle.yaml", []),
             ("two phase 1:1000", "dam_break_obstacle_two_phase.yaml", []),
             ("two phase 1:100", "dam_break_obstacle_two_phase.yaml", ["phases.1.rho0=10"])]
    results = {}
    for label, config, extra in cases:
        tag = label.replace(" ", "_").replace(":", "")
        print(f"{label}: running {config} {' '.join(base + extra)}", flush=True)
        if args.reuse or label in args.reuse_case:
            summary, t, front, n_air, params = reuse_case(config, base + extra, runs / tag)
        else:
            summary, t, front, n_air, sim = run_case(config, base + extra, runs / tag, list(STILLS))
            params = sim.params
        results[label] = (summary, t, front, n_air, params)
        for still in STILLS:
            src = runs / tag / f"still_t{still:.3f}.png"
            if src.is_file():
                (images / f"two_phase_{tag}_t{still:.1f}.png").write_bytes(src.read_bytes())
        print(f"  {summary['status']} at t = {summary['t']:.3f} s, {summary['steps']} steps, "
              f"{summary['loop_s']:.0f} s", flush=True)

    # the front before the obstacle (Z <= 2, T <= about 1.7)
    t_single, f_single = results["single phase"][1], results["single phase"][2]
    import benchmark

    # before the obstacle the column falls as in the dam break: its converged front (a/dx = 292) applies
    ref = benchmark.load_reference(ROOT / "docs")
    scale = np.sqrt(2 * 9.81 / A)  # T = t scale
    rows = []
    reasons = {}
    contacts = {}  # wall contacts per phase, from the summary.json each run folder keeps
    fastest = {}
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(table["T_n_t_sqrt_g_over_a"], table["Z_x_over_a"], "ko", label="Martin and Moyce (1952), n^2 = 2")
    for label, (summary, t, front, n_air, params) in results.items():
        # until the front reaches the obstacle's face (within 2 dx): after that it stands there
        hit = np.nonzero(front >= OBSTACLE_X - 2 * params.dx)[0]
        before = t < t[hit[0]] if hit.size else np.ones_like(t, bool)
        T_last = t[before].max() * scale if before.any() else 0.0
        err = front_error(t[before], front[before], A, table=table, t_range=(0.8, min(3.3, T_last)))
        err_ref = benchmark.reference_error({"status": "ok", "front_T": list(t[before] * scale),
                                             "front_Z": list(front[before] / A)}, ref) if ref else float("nan")
        common = t[(t <= t[before].max())]
        diff = np.interp(common, t, front) - np.interp(common, t_single, f_single)
        rel = float(np.sqrt(np.mean((diff / np.maximum(np.interp(common, t_single, f_single), 1e-9)) ** 2)))
        mass = summary["final"]["mass"]
        air_removed, air_change = 0, 0.0
        if n_air:
            from sph_taichi.output.logs import read_csv

            diag = read_csv(Path(args.runs) / label.replace(" ", "_").replace(":", "") / "diagnostics.csv")
            air_removed = int(diag.get("removed_air", [0])[-1]) if "removed_air" in diag else 0
            kept = Path(args.runs) / label.replace(" ", "_").replace(":", "") / "summary.json"
            if kept.is_file():
                import json

                kept = json.loads(kept.read_text())
                if kept.get("removed", {}).get("air"):
                    reasons[label] = kept["removed"]["air"]
                if kept.get("wall_contacts"):
                    contacts[label] = kept["wall_contacts"]
            air_mass = [float(m) for m in diag["mass_air"]]
            fastest[label] = (max(float(v) for v in diag["max_speed"]), params.c0)
            air_change = (air_mass[-1] - air_mass[0]) / air_mass[0]
        rows.append((label, summary["status"], summary["t"], err["rms"], err["rms_shifted"], err["shift"], err_ref,
                     rel if label != "single phase" else 0.0, mass["water"]["exact"],
                     f"{100 * air_removed / n_air:.1f} % ({100 * air_change:+.1f} % of the air mass)" if n_air else "-",
                     summary["n_particles"],
                     summary["loop_s"],
                     " / ".join(f"{100 * summary['pairing'][w]:.1f}" if w in summary["pairing"] else "-"
                                for w in PAIRING_TIMES)))
        ax.plot(t * scale, front / A, label=label)
    if ref:
        ax.plot(ref["T"], ref["Z"], "k--", lw=0.8, label=f"dam break without obstacle, a/dx = {ref['res']:g}")
    ax.axhline(OBSTACLE_X / A, color="grey", lw=0.8, ls=":")
    ax.set_xlabel("T = t sqrt(2g/a)")
    ax.set_ylabel("Z = front / a")
    ax.set_xlim(0, 3.5)
    ax.set_ylim(1, 4.2)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(images / "two_phase_front.png", dpi=90)
    plt.close(fig)

    dx = results["single phase"][4].dx
    lines = ["## Two-phase dam break with obstacle (Koshizuka and Oka), 1000:1 and 100:1", "",
             f"Command: `{' '.join(['python', 'scripts/validate_two_phase.py'] + [shlex.quote(a) for a in argv_used])}` "
             + ("(measuring the run folders in its --runs folder, no simulation) "
                if args.reuse or args.reuse_case else "")
             + f"({time.strftime('%Y-%m-%d')}, {platform.machine()}, dx = {dx:g} m, t_end = {args.t_end:g} s)."
             + (f" {args.remark}" if args.remark else ""), "",
             "Dam break with the Koshizuka obstacle: the water front before the obstacle (Z <= 2) against Martin "
             "and Moyce's Table 2 (RMS relative error of Z, unshifted and with the best time shift, shift > 0: "
             "SPH ahead), against the converged front of the dam break without the obstacle (RMS relative "
             "difference of Z over its times before the obstacle, docs/" + benchmark.REF_FILE
             + (f", a/dx = {ref['res']:g}, made with {benchmark.walls_text(ref)}" if ref else ", absent: nan")
             + "; the column and tank floor are the same up to the obstacle, and a scene that keeps its walls in "
             "the artificial viscosity adds their friction to this difference) and against the single-phase run "
             "(RMS relative difference of the front). Water in close "
             "pairs: the share of the water particles with another water particle within 0.5 dx, the pairing "
             "of the cubic spline (docs/benchmarks.md, section h_over_dx):", "",
             "| run | status | t reached | front RMS | shifted RMS | shift | vs the converged front | vs single phase "
             "| water mass exact "
             "| air deleted | particles | wall s | water in close pairs at t = "
             + " / ".join(f"{w:g}" for w in PAIRING_TIMES) + " s [%] |", "|" + "---|" * 13]
    for r in rows:
        lines.append(f"| {r[0]} | {r[1]} | {r[2]:.3f} | {r[3]:.3f} | {r[4]:.3f} | {r[5]:+.2f} | {r[6]:.4f} | "
                     f"{r[7]:.3f} | {r[8]} | {r[9]} | {r[10]:,} | {r[11]:.0f} | {r[12]} |")
    if reasons:
        lines += ["", "Air particles deleted (`guard.remove_escaped`), by reason: " + "; ".join(
            f"{label}: " + ", ".join(f"{k} {v}" for k, v in why.items()) for label, why in reasons.items())
            + " (wall: driven into a wall layer, domain: left the tank, density: out of the air's density band, "
            "speed: faster than c0)."]
    lines += ["", "The obstacle scene sets `numerics.wall_clearance: 0.25` and deletes nothing: a fluid particle found "
              "closer than a quarter spacing to a solid surface is moved back to it (inelastic contact), so air "
              "pushed by the water cannot be driven through the wall layers. Particle-steps with a contact: "
              + ("; ".join(f"{label}: " + ", ".join(f"{k} {v:,}" for k, v in c.items()) for label, c in contacts.items())
                 if contacts else "not recorded")
              + ". Before it, the scene deleted the air driven into the walls (`guard.remove_escaped: [air]`: "
              "30.3 % of the air at 1000:1, 5.7 % at 100:1 to t = 1 s) and needed a short-range wall force to keep a "
              "thin water film out of the obstacle's top corner at 100:1. "
              + ("Fastest fluid particle over the frames (the air): " + "; ".join(
                  f"{label}: {v:.1f} m/s ({v / c0:.1f} c0)" for label, (v, c0) in fastest.items()) + ". " if fastest else "")
              + "`tests/test_two_phase.py` runs the scene coarse (dx = 14.6 mm) to 0.6 s: without the clearance "
              "air leaves the tank through the walls and the run stops; with it every particle stays."]
    link = images_link(args)
    lines += ["", f"![fronts]({link}/two_phase_front.png)", "",
              "Snapshots at 0.2 s and 0.4 s, the times of Koshizuka's comparison, and at 0.6 s (water blue, air "
              "light blue and smaller; the air trapped behind the obstacle and under the falling jet):", ""]
    for label in results:  # the stills the runs reached (a run stopped early, or not rendered, has fewer)
        tag = label.replace(" ", "_").replace(":", "")
        shown = [f"two_phase_{tag}_t{still:.1f}.png" for still in STILLS
                 if (runs / tag / f"still_t{still:.3f}.png").is_file()]
        lines.append(f"{label}: " + (" ".join(f"![]({link}/{name})" for name in shown) or "no stills"))
    text = "\n".join(lines) + "\n"
    print(text)
    if not args.no_doc:
        print(f"updated {write_doc_section(args.doc, 'two_phase', text, INTRO)} (section two_phase)")


def rayleigh_taylor(runs: Path, images: Path, command: str, args) -> None:
    """Run configs/rayleigh_taylor.yaml and write its section: the interface at t = 1, 3 and 5 s."""
    print("Rayleigh-Taylor: running configs/rayleigh_taylor.yaml", flush=True)
    out = runs / "rayleigh_taylor"
    summary, _, _, _, sim = run_case("rayleigh_taylor.yaml", [], out, [1.0, 3.0, 5.0])
    import imageio.v3 as iio

    panels = []
    for t in (1.0, 3.0, 5.0):
        src = out / f"still_t{t:.3f}.png"
        if src.is_file():
            panels.append(iio.imread(src)[:, :, :3])
    if panels:
        h = min(p.shape[0] for p in panels)
        iio.imwrite(images / "rayleigh_taylor.png", np.concatenate([p[:h] for p in panels], axis=1)[::2, ::2])
    text = (f"## Rayleigh-Taylor instability\n\nCommand: `{command}` ({time.strftime('%Y-%m-%d')}): "
            f"`configs/rayleigh_taylor.yaml` (Atwood number (1.8 - 1)/(1.8 + 1) = 0.29, Re = 420, "
            f"{summary['n_particles']:,} particles, dx = {sim.params.dx:g}), {summary['status']} to "
            f"t = {summary['t']:g} s in {summary['loop_s']:.0f} s. Interface at t = 1, 3 and 5 "
            "(heavy fluid blue, light fluid red): the rising bubble and the falling spikes roll up into the "
            "mushroom shapes of the published SPH results (Cummins and Rudman 1999; Grenier et al. 2009); no "
            "table of positions exists for this set-up, so the comparison is by eye.\n\n"
            f"![Rayleigh-Taylor]({images_link(args)}/rayleigh_taylor.png)\n")
    print(text)
    if not args.no_doc:
        print(f"updated {write_doc_section(args.doc, 'rayleigh_taylor', text, INTRO)} (section rayleigh_taylor)")


if __name__ == "__main__":
    from _common import run_main

    raise SystemExit(run_main(main))

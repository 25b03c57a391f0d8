"""The periodic stepped channel run long: does its flow reach a terminal state, and with what friction?

    python scripts/stepped_channel_terminal.py --runs $TMPDIR/sct            # both variants to t = 10 s
    python scripts/stepped_channel_terminal.py --runs $TMPDIR/sct --reuse    # analyse the run folders there
    python scripts/stepped_channel_terminal.py --runs $TMPDIR/sct --t-end 0.4 --windows 0.1:0.2,0.2:0.4 --no-doc

The config (default stepped_channel_d080) runs through the CLI to --t-end with one probe per averaging
window (the config's probe line, each probe with its own window), frames every --interval and no rendering.
Each variant runs it with its overrides: by default the shipped config and, beside it, the air refill off
where the config refills (`--variant norefill=air.refill_every=null --variant norefill=air.refill_max_fill=null
--variant norefill=air.refill_open=false`) or on where it does not (refill, with the 2.5 and 18 cm configs'
settings); a label given more than once collects all its overrides.

For each window, from the mean air concentration along the probe line as validate_stepped_channel.py
measures it: dw/dc, Y90/dc and Ce (dc from the inflow's discharge), the discharge q through the line, the
clear-water velocity U = q / dw and the friction factor that uniform flow with that U and dw would have,
f = 8 g dw sin(theta) / U^2 (Ohtsu et al. 2004 give f for quasi-uniform skimming flow), the kinetic energy
at the window's ends (level in a terminal state), the air share and the empty space of the step cavities,
and the air in the water (sph_taichi.analysis.air_in_water). Writes the stepped_channel_terminal section of
docs/validation.md (--section) and docs/images/<section>.png (kinetic energy, cavity air, empty cavity space
and air in the water against time), unless --no-doc.
"""
from __future__ import annotations

import argparse
import json
import math
import shlex
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))

import validate_stepped_channel as vsc  # noqa: E402
from _common import check_scene, parse_variants, positive, plt  # noqa: E402
from sph_taichi.analysis import write_doc_section  # noqa: E402

SECTION = "stepped_channel_terminal"
NOREFILL = ("norefill=air.refill_every=null", "norefill=air.refill_max_fill=null", "norefill=air.refill_open=false")
REFILL = ("refill=air.refill_every=20", "refill=air.refill_max_fill=0.5", "refill=air.refill_open=true")


def default_variants(config: str) -> tuple[str, ...]:
    """The shipped config, and beside it the refill off if the config refills the air, on if it does not."""
    air = yaml.safe_load((ROOT / "configs" / f"{config}.yaml").read_text()).get("air") or {}
    return ("shipped=",) + (NOREFILL if air.get("refill_every") is not None else REFILL)


def parse(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default="stepped_channel_d080", help="a shipped stepped-channel config (stem)")
    ap.add_argument("--runs", type=Path, required=True, help="folder of the run folders (one per variant)")
    ap.add_argument("--reuse", action="store_true", help="analyse the run folders in --runs, do not run")
    ap.add_argument("--t-end", type=positive(float), default=10.0, help="simulated seconds (default 10)")
    ap.add_argument("--windows", default="2.5:4,5.5:7,8.5:10", help="averaging windows T0:T1, comma-separated")
    ap.add_argument("--interval", type=positive(float), default=0.05, help="output interval of the frames [s]")
    ap.add_argument("--variant", action="append", default=None, metavar="LABEL=KEY=VALUE",
                    help="a run with an override (LABEL= for none); default: shipped= and, where the config "
                    "refills the air, " + ", ".join(NOREFILL) + ", else " + ", ".join(REFILL))
    ap.add_argument("--section", default=SECTION, help=f"docs section and figure name (default {SECTION})")
    ap.add_argument("--no-doc", action="store_true", help="print the table, write neither docs nor the figure")
    args = ap.parse_args(argv)
    raw = args.windows
    try:
        args.windows = [tuple(float(t) for t in w.split(":")) for w in raw.split(",")]
    except ValueError:
        args.windows = []
    if not args.windows or not all(len(w) == 2 and 0 <= w[0] < w[1] <= args.t_end for w in args.windows):
        ap.error(f"--windows {raw!r}: give T0:T1 pairs with 0 <= T0 < T1 <= --t-end, comma-separated")
    if not (ROOT / "configs" / f"{args.config}.yaml").is_file():
        ap.error(f"--config {args.config}: no configs/{args.config}.yaml (give a shipped config's stem)")
    args.variants = parse_variants(ap, args.variant or default_variants(args.config))
    return args


def write_config(args, path: Path) -> None:
    config = yaml.safe_load((ROOT / "configs" / f"{args.config}.yaml").read_text())
    probe = config["probes"][0]
    config["probes"] = [dict(probe, name=f"{probe['name']}_{k}", average=list(w)) for k, w in enumerate(args.windows)]
    config["numerics"]["t_end"] = args.t_end
    config["output"]["interval"] = args.interval
    config["render"] = None
    path.write_text(yaml.safe_dump(config, sort_keys=False))


def run_variant(args, label: str, overrides: list[str]) -> None:
    cfg = args.runs / f"{label}.yaml"
    write_config(args, cfg)
    cmd = [sys.executable, "-m", "sph_taichi", str(cfg), "--out", str(args.runs / label), "--quiet"]
    for s in overrides:
        cmd += ["--set", s]
    print(f"{label}: {shlex.join(cmd[1:])}", flush=True)
    if subprocess.call(cmd, cwd=ROOT) != 0:
        print(f"{label}: the run did not finish; analysing what it kept", flush=True)


def analyse(label: str, out: Path) -> dict:
    config = yaml.safe_load((out / "config.yaml").read_text())
    summary = json.loads((out / "summary.json").read_text())
    geo = vsc.steps_geometry(config)
    q_in = vsc.inflow_discharge(config)
    dc = vsc.critical_depth(q_in)
    d = vsc.diagnostics(out / "diagnostics.csv")
    cav = vsc.cavity_air(out, geo)
    rows = []
    for probe in config["probes"]:
        w = probe["average"]
        mean = out / "probes" / f"{probe['name']}_mean.csv"
        # a run that stopped before a window's end has no kinetic energy there (np.interp would hold its last)
        row = {"window": w, "ke": [float(np.interp(t, d["t"], d["kinetic_energy"])) if t <= d["t"][-1] else math.nan
                                   for t in w]}
        if mean.is_file() and d["t"][-1] >= w[1]:
            m = vsc.read_mean(mean)
            pm = vsc.profile_measures(m, geo)
            q = vsc.probe_discharge(m, pm)
            U = q / pm["dw"] if pm["dw"] > 0 else math.nan
            row.update(dw=pm["dw"], Y90=pm["Y90"], Ce=pm["Ce"], q=q, U=U,
                       f=8.0 * vsc.G * pm["dw"] * math.sin(pm["theta"]) / U ** 2 if U > 0 else math.nan)
        sel = (cav["t"] >= w[0]) & (cav["t"] <= w[1])
        for key in ("air", "born_in", "empty", "in_water"):
            row[f"cavity_{key}"] = float(np.nanmean(cav[key][sel])) if sel.any() else math.nan
        rows.append(row)
    params = json.loads((out / "params.json").read_text())
    return {"label": label, "scene": params.get("scene", ""), "summary": summary, "q_in": q_in, "dc": dc,
            "S": geo["S"], "S_dc": geo["S"] / dc, "rows": rows, "t": d["t"], "ke": d["kinetic_energy"],
            "cav_t": cav["t"], "cav_air": cav["air"], "cav_empty": cav["empty"], "in_water": cav["in_water"],
            "overrides": params.get("overrides", [])}


def heading(scene: str, section: str) -> str:
    """The section's title: the scene and the section's own name, which tells the many runs of the same
    scene apart in the contents of docs/validation.md."""
    return f"## Stepped channel: the periodic flow run long ({scene}; section {section})"


def report(results: list[dict], command: str, figure: str | None, section: str = SECTION) -> str:
    corr = vsc.correlation(results[0]["S_dc"]) or {}
    ref = lambda k: f" (Ohtsu {corr[k]:.3f})" if k in corr else ""  # noqa: E731
    r0 = results[0]
    lines = [heading(r0["scene"], section), "",
             f"Command: `{command}` ({time.strftime('%Y-%m-%d')}). q in = {r0['q_in']:.4f} m^2/s, "
             f"dc = {r0['dc']:.4f} m, S/dc = {r0['S_dc']:.3f}. U = q / dw is the clear-water velocity through "
             "the probe line and f = 8 g dw sin(theta) / U^2 the friction factor of uniform flow at that U "
             "and dw. \"Air in the cavities\" is the air's share of the fluid volume in the step cavities "
             "below the pseudo-bottom, \"cavities empty\" the share of their area that no particle fills "
             "(voids, neither water nor air: 1 - the particles' volume m / rho over the cavities' area; within a few "
             "per cent of 0 while water fills them; below 0 where the particles' m / rho add up to more than the "
             "space they take, as seen while the cavities hold air). \"Air in the water\" is the air's volume in the "
             "support of the water's bulk per the water's own, averaged over the bulk and the window "
             "(sph_taichi.analysis.air_in_water: 0.001 below a sharp interface of two lattices, 1 where air "
             "particles lie between the water's as densely as the water's own). \"Refilled there\" is the share of "
             "the cavities' air that the refill put into them (air first seen inside them after the start, at the "
             "frames' interval).", "",
             f"| run | window [s] | dw/dc{ref('dw_over_dc')} | Y90/dc{ref('Y90_over_dc')} | Ce{ref('Ce')} | "
             f"q / q in | U [m/s] | f{ref('f')} | kinetic energy at the window's ends [J/m] | air in the cavities | "
             "of it refilled there | cavities empty | air in the water |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    fmt = lambda v, f="{:.3f}": "-" if v is None or not math.isfinite(v) else f.format(v)  # noqa: E731
    for r in results:
        for row in r["rows"]:
            lines.append(
                f"| {r['label']} | {row['window'][0]:g} to {row['window'][1]:g} | "
                f"{fmt(row.get('dw', math.nan) / r['dc'])} | {fmt(row.get('Y90', math.nan) / r['dc'])} | "
                f"{fmt(row.get('Ce'))} | {fmt(row.get('q', math.nan) / r['q_in'], '{:.2f}')} | "
                f"{fmt(row.get('U'), '{:.2f}')} | {fmt(row.get('f'), '{:.4f}')} | "
                f"{fmt(row['ke'][0], '{:.1f}')} / {fmt(row['ke'][1], '{:.1f}')} | "
                f"{fmt(100 * row['cavity_air'], '{:.1f}')} % | {fmt(100 * row['cavity_born_in'], '{:.0f}')} % | "
                f"{fmt(100 * row['cavity_empty'], '{:.1f}')} % | {fmt(row['cavity_in_water'], '{:.3f}')} |")
    lines += ["", "The same windows against the flow's own discharge: dc_q = (q^2 / g)^(1/3) from q through the probe "
              "line, and Ohtsu's correlations at S/dc_q (the periodic period sets its discharge by the water it holds "
              "and its friction, not by the inflow's).", "",
              "| run | window [s] | dc_q [m] | S/dc_q | dw/dc_q (Ohtsu) | Y90/dc_q (Ohtsu) | Ce (Ohtsu) | f (Ohtsu) |",
              "|---|---|---|---|---|---|---|---|"]
    for r in results:
        for row in r["rows"]:
            q = row.get("q", math.nan)
            if not (q > 0):
                continue
            dcq = vsc.critical_depth(q)
            c = vsc.correlation(r["S"] / dcq) or {}
            both = lambda v, k, f="{:.3f}": f"{fmt(v, f)} ({fmt(c.get(k), f)})"  # noqa: E731
            lines.append(f"| {r['label']} | {row['window'][0]:g} to {row['window'][1]:g} | {dcq:.4f} | "
                         f"{r['S'] / dcq:.3f} | {both(row['dw'] / dcq, 'dw_over_dc')} | "
                         f"{both(row['Y90'] / dcq, 'Y90_over_dc')} | {both(row['Ce'], 'Ce')} | "
                         f"{both(row['f'], 'f', '{:.4f}')} |")
    lines.append("")
    for r in results:
        s = r["summary"]
        over = ", ".join(f"`{o}`" for o in r["overrides"]) or "none"
        lines.append(f"- {r['label']} (overrides {over}): status {s.get('status')}, t = {s.get('t', math.nan):.3g} s, "
                     f"{s.get('steps', 0):,} steps, loop {s.get('loop_s', math.nan):.0f} s.")
    if figure:
        lines += ["", f"![kinetic energy, cavity air, empty cavity space and air in the water]({figure})"]
    return "\n".join(lines) + "\n"


def plot(results: list[dict], path: Path) -> None:
    fig, (a, b, c, e) = plt.subplots(1, 4, figsize=(20, 4.2))
    for i, r in enumerate(results):
        # the colour cycle has 10 colours: further runs take them again with another line style
        style = dict(label=r["label"], color=f"C{i % 10}", linestyle=("-", "--", ":")[i // 10 % 3])
        a.plot(r["t"], r["ke"], **style)
        b.plot(r["cav_t"], 100 * np.asarray(r["cav_air"]), **style)
        c.plot(r["cav_t"], 100 * np.asarray(r["cav_empty"]), **style)
        e.plot(r["cav_t"], r["in_water"], **style)
    a.set(xlabel="t [s]", ylabel="kinetic energy [J/m]", title="kinetic energy")
    b.set(xlabel="t [s]", ylabel="air share of the cavities [%]", title="air in the step cavities")
    c.set(xlabel="t [s]", ylabel="area no particle fills [%]", title="empty space in the step cavities")
    e.set(xlabel="t [s]", ylabel="air / water in the bulk's support", title="air in the water")
    for ax in (a, b, c, e):
        ax.grid(alpha=0.3)
    e.legend(loc="center left", bbox_to_anchor=(1.02, 0.5), fontsize="small")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    args = parse(argv)
    if not args.reuse:
        for overrides in args.variants.values():
            check_scene(ROOT / "configs" / f"{args.config}.yaml", overrides)
    args.runs.mkdir(parents=True, exist_ok=True)
    results = []
    for label, overrides in args.variants.items():
        if not args.reuse:
            run_variant(args, label, overrides)
        out = args.runs / label
        if not (out / "summary.json").is_file():
            print(f"{label}: no run folder at {out}; skipped")
            continue
        results.append(analyse(label, out))
    if not results:
        sys.exit("nothing to analyse")
    command = "python scripts/stepped_channel_terminal.py " + shlex.join(sys.argv[1:] if argv is None else argv)
    figure = None
    if not args.no_doc:
        plot(results, ROOT / "docs" / "images" / f"{args.section}.png")
        figure = f"images/{args.section}.png"
    text = report(results, command.strip(), figure, args.section)
    print(text)
    if not args.no_doc:
        print("wrote", write_doc_section(ROOT / "docs" / "validation.md", args.section, text, vsc.INTRO))
    return 0


if __name__ == "__main__":
    from _common import run_main

    raise SystemExit(run_main(main))

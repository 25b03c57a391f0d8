"""Skimming flow over the 15.9 degree stepped channel: the time-averaged profiles at the step
centre against the quasi-uniform correlations of Ohtsu, Yasuda and Takahashi (2004).

    python scripts/validate_stepped_channel.py                  # run d = 2.5, 8, 18 cm, then compare
    python scripts/validate_stepped_channel.py --depths 080     # one depth
    python scripts/validate_stepped_channel.py --reuse          # compare runs already in --runs

Each case runs its config through the CLI (both stages: open, then periodic with the shift),
renders a movie and stills, and reads `probes/step_centre_mean.csv`. From the mean air
concentration C along the vertical line at the step centre, with y' the distance from the
pseudo-bottom (the line through the step edges) measured normal to it:

    Y90 = y' where C first reaches 0.9 going up,
    dw  = integral of (1 - C) dy' from 0 to Y90   (clear-water depth),
    Ce  = 1 - dw / Y90                             (mean air concentration),

compared with the correlations at the run's S/dc (`../shared/data/ohtsu2004_correlations_
theta15.9deg.csv`, dc = (q^2/g)^(1/3) with q = U d the inflow's unit discharge). Writes the
stepped_channel section of docs/validation.md and PNGs under docs/images/ (--doc and --images
move them; --no-doc prints the section only).
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import re
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from _common import check_scene, doc_options, figures_folder, images_link, out_folder  # noqa: E402
from sph_taichi.analysis import data_path, read_reference_csv, write_doc_section  # noqa: E402

INTRO = "# Validation\n\nMeasured by the scripts named in each section; every number comes from their runs.\n"
STILLS = (0.5, 1.0, 1.5, 2.5, 4.0)
G = 9.81


def parse(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--depths", nargs="+", default=["025", "080", "180"], help="config suffixes")
    ap.add_argument("--runs", type=out_folder, default=ROOT / "runs", help="folder of the run folders")
    ap.add_argument("--reuse", action="store_true", help="analyse existing run folders, do not run")
    ap.add_argument("--set", action="append", default=[], help="extra --set for every run")
    ap.add_argument("--remark", default="", help="a sentence for the report about how the runs were made "
                    "(e.g. what else the machine ran)")
    ap.add_argument("--also", action="append", default=[], metavar="LABEL=FOLDER",
                    help="analyse a further run folder (e.g. a variant made with --set) and report it under "
                    "LABEL (a name usable in file names)")
    doc_options(ap)
    return ap.parse_args(argv)


def run_case(name: str, out: Path, extra: list[str]) -> float:
    cmd = [sys.executable, "-m", "sph_taichi", str(ROOT / "configs" / f"{name}.yaml"), "--out", str(out), "--quiet"]
    for s in extra:
        cmd += ["--set", s]
    t0 = time.perf_counter()
    rc = subprocess.call(cmd)
    wall = time.perf_counter() - t0
    if rc != 0:
        print(f"{name}: the run exited with {rc}; analysing what it kept")
    try:  # the stills up to the time the run reached, and that time (its end)
        reached = float(json.loads((out / "summary.json").read_text())["t"])
        stills = sorted({t for t in STILLS if t <= reached} | {round(reached, 6)})
    except (OSError, ValueError, KeyError, TypeError):
        stills = list(STILLS)
    rc = subprocess.call([sys.executable, "-m", "sph_taichi", "render", str(out), "--output", "animation.mp4",
                          "--stills", ",".join(map(str, stills)), "--quiet"])
    if rc != 0:
        print(f"{name}: rendering exited with {rc}")
    return wall


def read_mean(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def steps_geometry(config: dict) -> dict:
    s = next(sol for sol in config["solids"] if sol["type"] == "steps")
    return {"S": s["step_height"], "l": s["step_length"], "origin": s["origin"]}


def profile_measures(m: dict, geo: dict) -> dict:
    """Y90, dw and Ce along the probe line from the mean concentration. Y90 is the first C = 0.9 crossing
    above the water: air that sits at the pseudo-bottom itself (a pocket over a cavity, C >= 0.9 at the
    line's lowest points) is below the water, not its surface, and counts in dw with its 1 - C."""
    S, tread = geo["S"], geo["l"]
    theta = math.atan(S / tread)
    x0 = float(m["x"][0])
    # pseudo-bottom through the step edges (origin, origin + (l, -S), ...)
    y_pb = geo["origin"][1] - (x0 - geo["origin"][0]) * S / tread
    yp = (m["y"] - y_pb) * math.cos(theta)
    C = np.clip(m["air_concentration"], 0.0, 1.0)
    above = yp >= 0.0
    yp_a, C_a = yp[above], C[above]
    water = np.nonzero(C_a < 0.9)[0]
    k = np.nonzero(C_a >= 0.9)[0]
    k = k[k > water[0]] if water.size else k[:0]
    if k.size == 0:
        return {"theta": theta, "yp": yp, "C": C, "Y90": math.nan, "dw": math.nan, "Ce": math.nan}
    j = k[0]
    # linear interpolation of the C = 0.9 crossing between points j-1 and j
    Y90 = yp_a[j - 1] + (0.9 - C_a[j - 1]) / (C_a[j] - C_a[j - 1]) * (yp_a[j] - yp_a[j - 1])
    ys = np.concatenate([[0.0], yp_a[:j], [Y90]])
    Cs = np.concatenate([[np.interp(0.0, yp, C)], C_a[:j], [0.9]])
    dw = integrate(1.0 - Cs, ys)
    return {"theta": theta, "yp": yp, "C": C, "Y90": float(Y90), "dw": dw, "Ce": 1.0 - dw / float(Y90)}


def inflow_discharge(config: dict) -> float:
    """The inflow's unit discharge q = U d [m^2/s]."""
    inflow = config["boundaries"]["inflow"]
    return inflow["velocity"] * inflow["depth"]


def critical_depth(q: float) -> float:
    """dc = (q^2 / g)^(1/3) of a unit discharge q."""
    return (q * q / G) ** (1.0 / 3.0)


def probe_discharge(m: dict, pm: dict) -> float:
    """The unit discharge through the probe line above the pseudo-bottom: the water share (1 - C) times the
    mean horizontal velocity, from the mean csv ``m`` and its profile_measures ``pm``."""
    above = pm["yp"] >= 0.0
    return integrate((1.0 - pm["C"][above]) * m["mean_u_x"][above], m["y"][above])


def integrate(y, x) -> float:
    """Trapezoidal integral (numpy 2 renamed trapz to trapezoid)."""
    rule = getattr(np, "trapezoid", None) or np.trapz
    return float(rule(y, x))


def correlation(S_over_dc: float) -> dict | None:
    t = read_reference_csv(data_path("ohtsu2004_correlations_theta15.9deg.csv"))
    lo, hi = t["S_over_dc"][0], t["S_over_dc"][-1]
    if not lo <= S_over_dc <= hi:
        return None
    return {k: float(np.interp(S_over_dc, t["S_over_dc"], t[k])) for k in ("Ce", "dw_over_dc", "Y90_over_dc", "f")}


def cavity_air(out: Path, geo: dict, n_cavities: int = 2) -> dict[str, np.ndarray]:
    """Air share of the fluid volume (V = m / rho) in the step cavities of the main region, frame by
    frame: cavity k is the triangle between riser k, its tread and the pseudo-bottom through the step
    edges, (x0 + k l, y0 - k S), (x0 + k l, y0 - (k + 1) S), (x0 + (k + 1) l, y0 - (k + 1) S).
    "empty" is the share of the triangles' area that no particle's volume fills (a void, which holds
    neither water nor air): 1 - (fluid volume) / (n_cavities S l / 2); near 0 while water fills them,
    below 0 where the particles' m / rho add up to more than the space they take (seen while the
    cavities hold air). "in_water" is sph_taichi.analysis.air_in_water over the whole frame: the air's
    share of the water's bulk's support (near 0 while the air stays outside the water, 1 where air
    particles lie between the water's as densely as the water's own). "born_in" is the share of the cavities'
    air made there by the refill: air particles first seen (in a frame after the first) inside the cavities,
    as against air of the start or brought in by the flow (a particle born since the frame before may have
    moved by then, so this is an estimate at the frames' interval)."""
    from sph_taichi.analysis import air_in_water
    from sph_taichi.output.vtk import read_frame, read_pvd

    S, tread = geo["S"], geo["l"]
    x0, y0 = geo["origin"]
    area = n_cavities * 0.5 * S * tread
    params = json.loads((out / "params.json").read_text())
    times, share, empty, in_water, born_in = [], [], [], [], []
    seen = np.zeros(0, dtype=np.int8)  # per id: 0 not yet seen, 1 seen first elsewhere, 2 born in a cavity
    for frame, (t, path) in enumerate(read_pvd(out / "series.pvd")):
        f = read_frame(path)
        x, y = f["points"][:, 0], f["points"][:, 1]
        fluid = f["kind"] == 0
        k = np.floor((x - x0) / tread)
        inside = fluid & (k >= 0) & (k < n_cavities)
        y_pb = y0 - (x - x0) * S / tread             # the pseudo-bottom
        y_tread = y0 - (k + 1) * S
        inside &= (y < y_pb) & (y >= y_tread)
        vol = f["mass"] / f["density"]
        v_all = float(vol[inside].sum())
        v_air = float(vol[inside & (f["phase"] == 1)].sum())
        air = fluid & (f["phase"] == 1)
        ids = f["id"].astype(np.int64)
        if ids.size and ids.max() >= seen.size:
            seen = np.concatenate([seen, np.zeros(ids.max() + 1 - seen.size, dtype=np.int8)])
        new = air & (seen[ids] == 0)
        seen[ids[new]] = np.where(inside[new] & (frame > 0), 2, 1)
        born_in.append(float(vol[inside & air & (seen[ids] == 2)].sum()) / v_air if v_air > 0 else math.nan)
        times.append(t)
        share.append(v_air / v_all if v_all > 0 else math.nan)
        empty.append(1.0 - v_all / area)
        in_water.append(air_in_water(f["points"][:, :2], vol, f["phase"], f["kind"], params["h"], params["kernel"]))
    return {"t": np.array(times), "air": np.array(share), "empty": np.array(empty), "in_water": np.array(in_water),
            "born_in": np.array(born_in)}


def diagnostics(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    out = {}
    for k in rows[0]:
        try:
            out[k] = np.array([float(r[k]) if r[k] != "" else math.nan for r in rows])
        except ValueError:
            out[k] = np.array([r[k] for r in rows])
    return out


def analyse(name: str, out: Path, wall: float | None) -> dict:
    import yaml

    config = yaml.safe_load((out / "config.yaml").read_text())
    summary = json.loads((out / "summary.json").read_text())
    geo = steps_geometry(config)
    q = inflow_discharge(config)
    dc = critical_depth(q)
    res = {"name": name, "out": out, "summary": summary, "geo": geo, "q": q, "dc": dc, "S_dc": geo["S"] / dc,
           "wall": wall if wall is not None else summary.get("setup_s", 0.0) + summary.get("loop_s", math.nan)}
    mean_path = out / "probes" / "step_centre_mean.csv"
    if mean_path.is_file():
        m = read_mean(mean_path)
        res["mean"] = m
        res.update(profile_measures(m, geo))
        res["q_probe"] = probe_discharge(m, res)
        res["samples"] = int(m["samples"][0])
        res["dc_probe"] = critical_depth(res["q_probe"]) if res["q_probe"] > 0 else math.nan
    d = diagnostics(out / "diagnostics.csv")
    res["diag"] = d
    per = d["stage"] == "periodic"
    if per.any():
        mw = d["mass_water"][per]
        res["mass_periodic"] = (float(mw.min()), float(mw.max()))
        res["t_periodic"] = float(d["t"][per][0])
        if "mass_air" in d:
            res["air_periodic"] = (float(d["mass_air"][per][0]), float(d["mass_air"][per][-1]))
    res["removed_air"] = float(d["removed_air"][-1]) if "removed_air" in d else 0.0
    res["added_air"] = float(d["added_air"][-1]) if "added_air" in d else None
    if (out / "series.pvd").is_file():
        cav = cavity_air(out, geo)
        res["cavity"] = cav
        window_ = config["probes"][0].get("average") or [cav["t"][0], cav["t"][-1]]
        sel = (cav["t"] >= window_[0]) & (cav["t"] <= window_[1])
        res["cavity_air_window"] = float(np.nanmean(cav["air"][sel])) if sel.any() else math.nan
        res["in_water_window"] = float(np.nanmean(cav["in_water"][sel])) if sel.any() else math.nan
        res["cavity_air_at"] = {tt: float(np.interp(tt, cav["t"], cav["air"])) for tt in (0.5, 1.0, 1.5)
                                if cav["t"][0] <= tt <= cav["t"][-1]}
    window = config["probes"][0].get("average") or [d["t"][0], d["t"][-1]]
    res["ke_window"] = [float(np.interp(t, d["t"], d["kinetic_energy"])) for t in window]
    res["window"] = window
    res["t_last"] = float(d["t"][-1])
    res["particles"] = int(d["n_active"].max())
    return res


def figure(results, images: Path) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    have = [r for r in results if "mean" in r]
    if not have:
        return ""
    fig, axs = plt.subplots(1, 3, figsize=(11, 4.2), sharey=True)
    for r in have:
        m, dc = r["mean"], r["dc"]
        y = r["yp"] / dc
        lab = f"dc = {100 * dc:.1f} cm"
        axs[0].plot(m["mean_u_x"] / math.sqrt(G * dc), y, ".-", label=lab)
        axs[1].plot(r["C"], y, ".-", label=lab)
        axs[2].plot(m["rms_u_x"] / math.sqrt(G * dc), y, ".-", label=lab + " u'")
        axs[2].plot(m["rms_u_y"] / math.sqrt(G * dc), y, ":", color=axs[2].lines[-1].get_color(), label=lab + " v'")
        c = correlation(r["S_dc"])
        if c is not None:
            axs[1].axhline(c["Y90_over_dc"], color=axs[1].lines[-1].get_color(), ls="--", lw=0.8)
    for ax in axs:
        ax.axhline(0.0, color="k", lw=0.6)
        ax.grid(alpha=0.3)
    axs[0].set_xlabel("mean u / sqrt(g dc)")
    axs[1].set_xlabel("air concentration C (dashed: Ohtsu Y90/dc)")
    axs[2].set_xlabel("turbulence intensity / sqrt(g dc)")
    axs[0].set_ylabel("y' / dc (normal to the pseudo-bottom; < 0 in the cavity)")
    axs[1].legend(fontsize=8)
    axs[2].legend(fontsize=7)
    fig.suptitle("stepped channel, 15.9 deg: time-averaged profiles at the step centre", fontsize=10)
    fig.tight_layout()
    images.mkdir(parents=True, exist_ok=True)
    path = images / "stepped_channel_profiles.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path.name


def geo_S(r) -> float:
    return r["geo"]["S"]


def fmt(v, f="{:.3f}"):
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f.format(v)


def report(results, images: Path, command: str, started: float, link: str = "images") -> str:
    """The section: figures drawn and stills copied into ``images``, which the doc reaches as ``link``."""
    fig = figure(results, images)
    rows, notes = [], []
    for r in results:
        c = correlation(r["S_dc"])
        s = r["summary"]
        status = s.get("status", "?")
        row = [r["name"], f"{100 * r['dc']:.1f}", f"{r['S_dc']:.3f}", status, f"{r['t_last']:.2f}",
               f"{r['window'][0]:g} to {r['window'][1]:g}", f"{r['particles']}", fmt(r["wall"], "{:.0f}"),
               str(r.get("samples", "-")),
               fmt(r.get("dw", math.nan) / r["dc"] if "dw" in r else None), fmt(c["dw_over_dc"] if c else None),
               fmt(r.get("Y90", math.nan) / r["dc"] if "Y90" in r else None), fmt(c["Y90_over_dc"] if c else None),
               fmt(r.get("Ce")), fmt(c["Ce"] if c else None),
               fmt(r.get("q_probe", math.nan) / r["q"] if "q_probe" in r else None, "{:.2f}")]
        rows.append(row)
        if c is None:
            notes.append(f"{r['name']}: S/dc = {r['S_dc']:.2f} lies outside the correlations' range (0.1 to 0.9, "
                         f"skimming flow ends at (S/dc)_s = 0.946 on this slope): the flow is not skimming flow and "
                         f"there is nothing to compare with.")
        elif "Ce" in r and not math.isnan(r["Ce"]):
            notes.append(f"{r['name']}: dw/dc {r['dw'] / r['dc']:.3f} against {c['dw_over_dc']:.3f} "
                         f"({100 * (r['dw'] / r['dc'] / c['dw_over_dc'] - 1):+.0f} %), Ce {r['Ce']:.3f} against "
                         f"{c['Ce']:.3f} ({100 * (r['Ce'] - c['Ce']):+.1f} points), Y90/dc "
                         f"{r['Y90'] / r['dc']:.3f} against {c['Y90_over_dc']:.3f}.")
        if "dc_probe" in r and not math.isnan(r["dc_probe"]) and "dw" in r and not math.isnan(r["dw"]):
            cp = correlation(geo_S(r) / r["dc_probe"])
            notes.append(f"{r['name']}: with dc from the discharge through the probe line instead "
                         f"(dc = {100 * r['dc_probe']:.1f} cm, S/dc = {geo_S(r) / r['dc_probe']:.3f}): dw/dc "
                         f"{r['dw'] / r['dc_probe']:.3f}, Y90/dc {r['Y90'] / r['dc_probe']:.3f}"
                         + (f" against {cp['dw_over_dc']:.3f} and {cp['Y90_over_dc']:.3f}" if cp else
                            " (S/dc outside the correlations' range)") + ".")
        if r["t_last"] < r["window"][1] * (1 - 1e-9):
            notes.append(f"{r['name']}: the run ended at t = {r['t_last']:.3g} s, before the end of its window "
                         f"(t = {r['window'][0]:g} to {r['window'][1]:g} s): its averages hold "
                         f"{r.get('samples', 0)} samples.")
        elif "ke_window" in r:
            k0, k1 = r["ke_window"]
            notes.append(f"{r['name']}: kinetic energy {k0:.1f} J/m at t = {r['window'][0]:g} s and {k1:.1f} J/m at "
                         f"t = {r['window'][1]:g} s: the averages are taken over a flow that is "
                         + ("still accelerating, so the turbulence intensities include the growth of the mean "
                            "over the window." if k1 > 1.1 * k0 else
                            "still slowing down, so the turbulence intensities include the fall of the mean over "
                            "the window." if k1 < k0 / 1.1 else "about steady (within 10 %)."))
        if "mass_periodic" in r:
            lo, hi = r["mass_periodic"]
            notes.append(f"{r['name']}: periodic from t = {r['t_periodic']:.2f} s, water mass in the period "
                         f"{lo:.4g} to {hi:.4g} kg/m (constant: nothing enters or leaves); {r['removed_air']:.0f} air "
                         f"particles deleted over the run"
                         + (f", {r['added_air']:.0f} added by the refill" if r.get("added_air") is not None else "")
                         + (f"; air mass in the period {r['air_periodic'][0]:.3g} kg/m at the switch and "
                            f"{r['air_periodic'][1]:.3g} kg/m at the end." if "air_periodic" in r else "."))
        if "cavity_air_window" in r:
            at = ", ".join(f"{100 * v:.0f} % at t = {tt:g} s" for tt, v in r["cavity_air_at"].items())
            notes.append(f"{r['name']}: air share of the fluid volume in the two step cavities of the main region "
                         f"(below the pseudo-bottom): {at}; {100 * r['cavity_air_window']:.1f} % on average over "
                         f"t = {r['window'][0]:g} to {r['window'][1]:g} s.")
        if math.isfinite(r.get("in_water_window", math.nan)):
            notes.append(f"{r['name']}: air in the water (the air's volume in the support of the water's bulk per the "
                         f"water's own, sph_taichi.analysis.air_in_water; 1 where air lies between the water's "
                         f"particles as densely as the water's own): {r['in_water_window']:.3f} on average over "
                         f"t = {r['window'][0]:g} to {r['window'][1]:g} s.")
        if status != "ok":
            notes.append(f"{r['name']}: the run stopped: {s.get('message', '')[:300]}")
    headers = ["case", "dc [cm]", "S/dc", "status", "t reached [s]", "window [s]", "particles (max)", "wall [s]",
               "samples", "dw/dc", "Ohtsu", "Y90/dc", "Ohtsu", "Ce", "Ohtsu", "q probe / q in"]
    table = "| " + " | ".join(headers) + " |\n|" + "|".join("---" for _ in headers) + "|\n" + "\n".join(
        "| " + " | ".join(r) + " |" for r in rows)
    stills = []
    for r in results:
        named = [(float(m.group(1)), f) for f in r["out"].glob("still_t*.png")
                 if (m := re.fullmatch(r"still_t([0-9.]+)", f.stem))]
        for t, src in sorted(named):
            dst = images / f"{r['name']}_t{t:.1f}.png"
            shutil.copyfile(src, dst)
            stills.append((r["name"], t, dst.name))
    prof = [f"![{r['name']} probe profile]({link}/{r['name']}_profile.png)" for r in results
            if (r["out"] / "probes" / "step_centre_profile.png").is_file()]
    for r in results:
        src = r["out"] / "probes" / "step_centre_profile.png"
        if src.is_file():
            shutil.copyfile(src, images / f"{r['name']}_profile.png")
    still_lines = "\n".join(f"![{n} at t = {t:g} s]({link}/{f})" for n, t, f in stills if "080" in n)
    return f"""## Stepped channel: skimming flow over 15.9 degree steps (Ohtsu et al. 2004)

Command: `{command}` ({time.strftime('%Y-%m-%d')}, {time.time() - started:.0f} s in all on this machine).

Configs `configs/stepped_channel_d*.yaml`: steps S = 0.05 m high and l = 0.175 m long, inflow at
critical depth (U = sqrt(g d), so dc = d), open stage with inflow and outflow to t = 1.5 s, then
periodic over the two steps of the main region with the shift (-L, +2S); probes every 20 steps
on the vertical line at the centre of the first step, averaged over each config's window (table). y' is the
distance from the pseudo-bottom (the line through the step edges) normal to it; Y90 is where the
mean concentration first reaches 0.9, dw = integral of (1 - C) dy' to Y90 and Ce = 1 - dw/Y90.
The Ohtsu columns are the correlations at the run's S/dc, quasi-uniform flow; their data scatter
is about +-20 %. "q probe / q in": the water discharge through the probe line,
integral of (1 - C) <u> dy, over the inflow's U d (1 if the period carries the inflow's discharge).

{table}

{chr(10).join('- ' + n for n in notes)}

Trapped air: the measure is the air share of the fluid volume below the pseudo-bottom (the
step cavities; notes above). The runs start with air-filled cavities. The shipped configs run at
the paper's density ratio, 100, with the short-range wall force (`numerics.wall_repulsion`). The
d = 8 and 18 cm configs have the mixing length near the solids (`numerics.sgs.mixing_length`, 0.09
of Ohtsu's Y90: 4.5 and 8.8 mm) and walls that take the water's tension (`numerics.wall_tension`,
with `numerics.wall_clearance`), and no air refill: the air of the start is all there is. Run to
t = 10 s, their periodic flows' friction factor is 0.83 to 0.93 and 0.90 to 1.00 of Ohtsu's over
the spacings run (sections stepped_channel_norefill and _norefill_d180). The d = 2.5 cm config
refills the air on free nodes next to the water every 20 steps (`air.refill_every`), only where the
particles fill less than half of a node's support (`air.refill_max_fill`) and only on nodes
connected to open space (`air.refill_open`); its refilled air gathers above the water, since
nothing removes air that has drifted away from it, so the air mass in the period grows over the
periodic stage (notes above). Variants listed with `--also` are named in the remark above.

The periodic period holds the water that was in it at the switch: its discharge is what the
open stage delivered, and two steps of 0.05 m are far less than the drop He/dc = 11 to 13 that
the correlations need for quasi-uniform flow. The comparison is therefore of the period's own
flow with the quasi-uniform one. The 8 and 18 cm configs average over t = 8.5 to 10 s and 18.5 to
20 s, where runs to t = 10 and 20 s found their kinetic energy levelled off (sections
stepped_channel_norefill and stepped_channel_d180_long; before 2026-12-24 both averaged over 2.5
to 4 s, a flow still speeding up); the 2.5 cm config, with no reference, over 2.5 to 4 s. The
notes give each run's kinetic energy at its window's ends.

{f'![profiles]({link}/{fig})' if fig else ''}

{chr(10).join(prof)}

{still_lines}
"""


def main(argv=None):
    args = parse(argv)
    if not args.reuse:
        for d in args.depths:
            check_scene(ROOT / "configs" / f"stepped_channel_d{d}.yaml", args.set)
    started = time.time()
    runs = Path(args.runs)
    results = []
    for d in args.depths:
        name = f"stepped_channel_d{d}"
        out = runs / name
        wall = None
        if not args.reuse:
            wall = run_case(name, out, args.set)
        if not (out / "summary.json").is_file():
            print(f"{name}: no run folder at {out}; skipped")
            continue
        results.append(analyse(name, out, wall))
        r = results[-1]
        print(f"{name}: status {r['summary'].get('status')}, t = {r['t_last']:.2f} s, Ce {r.get('Ce')}, "
              f"dw/dc {r.get('dw', math.nan) / r['dc']:.3f}")
    for item in args.also:
        label, _, folder = item.partition("=")
        if not (Path(folder) / "summary.json").is_file():
            print(f"{label}: no run folder at {folder}; skipped")
            continue
        results.append(analyse(label, Path(folder), None))
    if not results:
        sys.exit("nothing to compare")
    command = "python scripts/validate_stepped_channel.py " + shlex.join(sys.argv[1:])
    with figures_folder(args) as images:
        text = report(results, images, command.strip(), started, images_link(args))
    if args.remark:
        head, rest = text.split("\n\n", 2)[0:2], text.split("\n\n", 2)[2]
        text = "\n\n".join(head) + "\n\n" + args.remark.strip() + "\n\n" + rest
    print(text)
    if not args.no_doc:
        print(f"updated {write_doc_section(args.doc, 'stepped_channel', text, INTRO)} (section stepped_channel)")


if __name__ == "__main__":
    from _common import run_main

    raise SystemExit(run_main(main))

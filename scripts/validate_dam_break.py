"""Dam break (configs/dam_break.yaml) against Martin and Moyce (1952), n^2 = 2, at several
resolutions: surge front Z = z/a vs T = t sqrt(2g/a) (Table 2) and residual column height
H = eta/(2a) vs tau = t sqrt(g/a) (Table 6). Writes docs/images/dam_break_*.png and the
dam_break section of docs/validation.md.

    python scripts/validate_dam_break.py                       # a/dx = 20, 40, 73, 146
    python scripts/validate_dam_break.py --quick               # a/dx = 20 only
    python scripts/validate_dam_break.py --resolutions 20 40   # particles across the column
"""
from __future__ import annotations

import math
import time

import numpy as np

import _common as C
from _common import plt
from sph_taichi.analysis import column_height, data_path, front_error, height_error, read_reference_csv, surge_front

NAME = "dam_break"
FRONT_TABLE = "martin_moyce_1952_n2_2_a2.25in_front_table2.csv"
HEIGHT_TABLE = "martin_moyce_1952_n2_2_a2.25in_height_table6.csv"
TAU_MAX = 2.5
T_RANGE = (0.8, 3.3)
GAP = 3.0  # dx: water above a vertical gap this wide at the back wall is not the column
INSIDE = 0.25  # dx: a fluid particle whose centre is this far behind a wall surface is inside the wall


def main(argv=None):
    ap = C.parser(__doc__.split("\n\n")[0])
    from _common import positive
    ap.add_argument("--resolutions", type=positive(float), nargs="+", default=[20, 40, 73, 146],
                    help="particles across the column, a/dx (default: 20 40 73 146; 73 is the config's dx)")
    ap.add_argument("--quick", action="store_true", help="a/dx = 20 only")
    ap.add_argument("--t-end", type=float, default=0.4, help="simulated time [s] (default 0.4)")
    ap.add_argument("--interval", type=float, default=0.005, help="output interval [s] (default 0.005)")
    args = ap.parse_args(argv)
    resolutions = [20.0] if args.quick else args.resolutions
    started = time.perf_counter()

    front_table = read_reference_csv(data_path(FRONT_TABLE))
    height_table = read_reference_csv(data_path(HEIGHT_TABLE))
    results = []
    probe = C.load_scene(C.CONFIGS / "dam_break.yaml")
    a = probe.fluids[0].size[0]
    g = float(np.linalg.norm(probe.gravity))
    wall_x, floor_y = probe.solids[0].min[0], probe.solids[0].min[1]
    width = probe.solids[0].size[0]
    for n in resolutions:
        dx = a / n
        series = {"t": [], "front": [], "height": [], "highest": [], "inside": []}
        first_inside = {}

        def observe(sim, snap):
            d = sim.params.dx
            series["t"].append(sim.t)
            series["front"].append(surge_front(snap, d, wall_x=wall_x, floor_y=floor_y))
            series["height"].append(column_height(snap, d, wall_x=wall_x, floor_y=floor_y, max_gap=GAP))
            series["highest"].append(column_height(snap, d, wall_x=wall_x, floor_y=floor_y))
            x = snap["x"][snap["kind"] == 0]
            inside = ((x[:, 0] < wall_x - INSIDE * d) | (x[:, 0] > wall_x + width + INSIDE * d)
                      | (x[:, 1] < floor_y - INSIDE * d))
            series["inside"].append(int(inside.sum()))
            if inside.any() and not first_inside:
                first_inside.update(t=sim.t, x=x[np.nonzero(inside)[0][0]].astype(float).tolist())

        C.log(args, f"a/dx = {n:g} (dx = {dx:.6g} m) ...")
        overrides = [f"numerics.dx={dx!r}", f"numerics.t_end={args.t_end!r}",
                     f"output.interval={args.interval!r}", *C.runtime_overrides(args)]
        summary, _ = C.run("dam_break.yaml", overrides, observe)
        t = np.array(series["t"])
        front, height, highest = (np.array(series[k]) for k in ("front", "height", "highest"))
        # a run that stopped early is compared only where it has data
        T_last = t[-1] * math.sqrt(2 * g / a)
        fe = front_error(t, front, a, g, table=front_table, t_range=(T_RANGE[0], min(T_RANGE[1], T_last)))
        he = height_error(t, height, a, g, table=height_table, tau_max=TAU_MAX)
        hh = height_error(t, highest, a, g, table=height_table, tau_max=TAU_MAX)
        he_shift = height_error(t, height, a, g, table=height_table, tau_max=TAU_MAX,
                                shift_tau=fe["shift"] / math.sqrt(2.0))  # T = sqrt(2) tau
        Z_at_ref = np.interp(fe["T_ref"], fe["T"], fe["Z"])
        at_wall = np.nonzero(front >= wall_x + width - dx)[0]
        results.append({
            "n": n, "a": a, "g": g, "summary": summary, "front": fe, "height": he, "height_shifted": he_shift,
            "highest": hh, "T_last": T_last, "inside": max(series["inside"]), "first_inside": dict(first_inside),
            "short": T_last < T_RANGE[1] or t[-1] * math.sqrt(g / a) < TAU_MAX,
            "bias": float(np.mean((Z_at_ref - fe["Z_ref"]) / fe["Z_ref"])),
            "T_wall": float(t[at_wall[0]] * math.sqrt(2 * g / a)) if at_wall.size else math.nan,
            "Z_wall": (width - wall_x) / a,
        })
        C.log(args, f"  {summary['status']}: {summary['steps']} steps, {summary['loop_s']:.0f} s; front RMS "
                    f"{fe['rms']:.4f} (shifted {fe['rms_shifted']:.4f} at {fe['shift']:+.3f}), "
                    f"height max |dH| {he['max_abs']:.4f} (highest water {hh['max_abs']:.4f})")
        if summary["status"] != "ok":
            C.log(args, f"  {summary['message']}")

    headers = ["a/dx", "dx [mm]", *C.RUN_HEADERS, "front RMS, unshifted", "front RMS, shifted",
               "best shift dT (ms)", f"max abs dH, tau <= {TAU_MAX:g}", "same, front's shift",
               "same, highest water", "water inside walls", "status"]
    rows = []
    for r in results:
        s, fe = r["summary"], r["front"]
        ms = fe["shift"] / math.sqrt(2 * g / a) * 1e3
        rows.append([f"{r['n']:g}", f"{s['dx'] * 1e3:.3g}", *C.run_columns(s), f"{100 * fe['rms']:.1f} %",
                     f"{100 * fe['rms_shifted']:.1f} %", f"{fe['shift']:+.3f} ({ms:+.1f})",
                     f"{r['height']['max_abs']:.3f} (tau {r['height']['tau_at_max']:g})",
                     f"{r['height_shifted']['max_abs']:.3f}", f"{r['highest']['max_abs']:.3f}", str(r["inside"]),
                     s["status"] if s["status"] == "ok" else f"{s['status']} at t = {s['t']:.3f} s"])
    table = C.markdown_table(headers, rows)

    links = figures(args, results, front_table, height_table)
    text = C.header("Dam break: Martin and Moyce (1952), n^2 = 2", started) + f"""
Scene `configs/dam_break.yaml` (column a = {a:g} m by 2a in a 4a x 4a tank, h/dx and all other
numerics as in the config) with `numerics.dx = a/N`, t_end = {args.t_end:g} s, outputs every
{args.interval:g} s. Front: largest x of water within 3 dx of the floor plus dx/2
(`analysis.surge_front`), compared as Z = x/a with Table 2 at its points {T_RANGE[0]:g} <= T <= {T_RANGE[1]:g},
T = t sqrt(2g/a); RMS of the relative error, unshifted and with the best time shift dT in
[-0.5, 0.5] (dT > 0: the run is compared dT earlier, i.e. it is ahead). Height: top of the water
within 2 dx of the back wall that is continuous from the floor (no vertical gap over {GAP:g} dx),
plus dx/2 (`analysis.column_height` with `max_gap`), H = eta/(2a) against Table 6 at its points
tau = t sqrt(g/a) <= {TAU_MAX:g}, unshifted and with the front's shift (dtau = dT/sqrt 2); "highest
water" counts any water within 2 dx of the wall, drops included. "Water inside walls": the
largest number, over the outputs, of fluid particles whose centre is more than {INSIDE:g} dx behind a
wall surface (in the wall particle layers). Cost: the loop's wall time and particle-steps per
second (wall particles included) from the run summary.

{table}

![Surge front]({links['front']})

![Column height]({links['height']})

{interpretation(results)}
{instabilities(results)}"""
    C.publish(args, NAME, text, table)


def interpretation(results) -> str:
    rs = sorted(results, key=lambda r: r["n"])  # coarse to fine
    a, g = rs[0]["a"], rs[0]["g"]
    listing = C.listing
    ns = listing([r["n"] for r in rs], "g")
    ahead = [r for r in rs if r["bias"] > 0]
    if len(ahead) == len(rs):
        lead = "Unshifted, the SPH front runs ahead of the experiment at every resolution"
    elif not ahead:
        lead = "Unshifted, the SPH front lags behind the experiment at every resolution"
    else:
        lead = "Unshifted, the SPH front is ahead of the experiment at some resolutions and behind at others"
    rms = [100 * r["front"]["rms"] for r in rs]
    rms_s = [100 * r["front"]["rms_shifted"] for r in rs]
    shifts = [r["front"]["shift"] for r in rs]
    ms = [v / math.sqrt(2 * g / a) * 1e3 for v in shifts]
    out = [f"{lead}: mean relative lead {listing([100 * r['bias'] for r in rs], '+.1f')} % and RMS error "
           f"{listing(rms, '.1f')} % at a/dx = {ns}."]
    if len(rs) > 1:
        if all(b > a_ for a_, b in zip(rms, rms[1:])):
            out.append("The unshifted error grows with refinement: the finer the run, the faster its front.")
        elif all(b < a_ for a_, b in zip(rms, rms[1:])):
            out.append("The unshifted error shrinks with refinement.")
    out.append(f"The best time shift is dT = {listing(shifts, '+.3f')} ({listing(ms, '+.0f')} ms), a delay "
               f"of the size usually put down to the experiment's gate release; with it the RMS error is "
               f"{listing(rms_s, '.1f')} %, so once the start is aligned the front speed agrees with the "
               f"experiment to about {max(rms_s):.0f} %"
               + (" at every resolution (no clear trend with dx)." if len(rs) > 1 and not (
                   all(b <= a_ for a_, b in zip(rms_s, rms_s[1:]))) else "."))
    walls = [r for r in rs if r["T_wall"] < T_RANGE[1]]
    if walls:
        out.append(f"The front reaches the far wall (Z = {rs[0]['Z_wall']:g}) at T = "
                   f"{C.span([r['T_wall'] for r in walls], '{:.2f}')}, inside the compared range, so the last "
                   f"table points are compared with a front held at the wall.")
    band = [r["height"]["max_abs"] for r in rs]
    shifted = [r["height_shifted"]["max_abs"] for r in rs]
    within = all(v <= 0.05 for v in band)
    out.append(f"The column height at the back wall deviates from Table 6 by at most {listing(band, '.3f')} "
               f"(tau <= {TAU_MAX:g}), {'within' if within else 'at or just beyond' if max(band) < 0.07 else 'beyond'} "
               f"the ~0.05 that ../shared/data/README.md gives; shifted by the front's dT it deviates by "
               f"{listing(shifted, '.3f')}, so the delay that fits the front "
               f"{'does not fit' if np.mean(shifted) > np.mean(band) else 'also fits'} the column's fall.")
    walled = [r for r in rs if r["inside"]]
    if walled:
        where = "; ".join(f"a/dx = {r['n']:g}: up to {r['inside']}, the first at t = {r['first_inside']['t']:.3f} s, "
                          f"(x, y) = ({r['first_inside']['x'][0]:.4f}, {r['first_inside']['x'][1]:.4f}) m"
                          for r in walled)
        clean = [r for r in rs if not r["inside"]]
        out.append(f"Water gets into the wall particle layers ({where})"
                   + (f"; none at a/dx = {listing([r['n'] for r in clean], 'g')}" if clean else "") + ".")
        drops = [r for r in walled if r["highest"]["max_abs"] > r["height"]["max_abs"] + 0.05]
        if drops:
            out.append(f"Particles caught in the back wall near the top of the column stay there and slide down "
                       f"slowly; they are what the 'highest water' measure sees (deviations up to "
                       f"{max(r['highest']['max_abs'] for r in drops):.2f}), and why the column height above "
                       f"stops at the first gap.")
        crossed = [r for r in rs if r["summary"]["status"] != "ok" and "left the domain" in r["summary"]["message"]]
        if crossed:
            out.append(f"At a/dx = {listing([r['n'] for r in crossed], 'g')} a particle went through a wall and "
                       f"the guard stopped the run (below).")
    return " ".join(out)


def instabilities(results) -> str:
    bad = [r for r in results if r["summary"]["status"] != "ok"]
    if not bad:
        return ""
    lines = ["", "Runs that did not finish (the solver's guard stopped them; numbers above use the data "
                 "up to that time):", ""]
    for r in bad:
        note = (f" Before that it covered T <= {r['T_last']:.2f}, tau <= {r['T_last'] / math.sqrt(2):.2f}"
                + ("; the comparison ranges are cut there." if r["short"] else ", all of the compared range."))
        lines.append(f"- a/dx = {r['n']:g}: {r['summary']['message']}.{note}")
    return "\n".join(lines) + "\n"


def figures(args, results, front_table, height_table) -> dict:
    links = {}
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), sharey=True)
    for ax, shifted in zip(axes, (False, True)):
        ax.plot(front_table["T_n_t_sqrt_g_over_a"], front_table["Z_x_over_a"], "ko", mfc="none",
                label="Martin & Moyce, Table 2")
        for r in results:
            fe = r["front"]
            s = fe["shift"] if shifted else 0.0
            label = f"a/dx = {r['n']:g}" + (f", dT = {s:+.2f}" if shifted else "")
            ax.plot(fe["T"] + s, fe["Z"], label=label)  # run at T matches the experiment at T + dT
        ax.axvspan(0.8, 3.3, color="0.92", zorder=0)
        ax.set_xlabel("T = t sqrt(2g/a)")
        ax.set_title("shifted by the best dT" if shifted else "unshifted")
        ax.set_xlim(0, 4)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("Z = z/a")
    links["front"] = C.save_figure(fig, args, "dam_break_front.png")

    fig, ax = plt.subplots(figsize=(6, 4.2))
    ax.plot(height_table["tau_t_sqrt_g_over_a"], height_table["H_eta_over_n2a"], "ko", mfc="none",
            label="Martin & Moyce, Table 6")
    for k, r in enumerate(results):
        ax.plot(r["height"]["tau"], r["height"]["H"], color=f"C{k}", label=f"a/dx = {r['n']:g}")
        ax.plot(r["highest"]["tau"], r["highest"]["H"], ":", color=f"C{k}", lw=1,
                label="highest water" if k == len(results) - 1 else None)
    ax.axvline(TAU_MAX, color="0.6", ls=":")
    ax.set_xlabel("tau = t sqrt(g/a)")
    ax.set_ylabel("H = eta/(2a)")
    ax.set_xlim(0, max(r["height"]["tau"].max() for r in results) + 0.2)
    ax.set_ylim(0, 1.05)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    links["height"] = C.save_figure(fig, args, "dam_break_height.png")
    return links


if __name__ == "__main__":
    from _common import run_main

    raise SystemExit(run_main(main))

"""Hydrostatic tank (configs/hydrostatic.yaml; Adami, Hu and Adams 2012) at several particle
spacings: the row-averaged pressure against p = rho0 g (H - y) at the end of the run, and the
maximum and RMS speed over time. Writes docs/images/hydrostatic_*.png and the hydrostatic
section of docs/validation.md.

    python scripts/validate_hydrostatic.py                    # dx = 0.05, 0.025, 0.0125, t_end = 20 s
    python scripts/validate_hydrostatic.py --quick            # dx = 0.05 only
    python scripts/validate_hydrostatic.py --dx 0.05 0.025 --t-end 10
"""
from __future__ import annotations

import math
import time

import numpy as np

import _common as C
from _common import plt
from sph_taichi.analysis import data_path, nearest_neighbours, read_reference_csv, row_profile

NAME = "hydrostatic"
TABLE = "hydrostatic_tank_adami2012.csv"


def main(argv=None):
    ap = C.parser(__doc__.split("\n\n")[0])
    ap.add_argument("--dx", type=float, nargs="+", default=[0.05, 0.025, 0.0125],
                    help="particle spacings [m] (default: 0.05 0.025 0.0125; 0.025 is the config's)")
    ap.add_argument("--quick", action="store_true", help="dx = 0.05 only")
    ap.add_argument("--t-end", type=float, default=None, help="simulated time [s] (default: the config's)")
    ap.add_argument("--interval", type=float, default=0.1, help="output interval [s] (default 0.1)")
    args = ap.parse_args(argv)
    spacings = [0.05] if args.quick else args.dx
    started = time.perf_counter()

    probe = C.load_scene(C.CONFIGS / "hydrostatic.yaml")
    t_end = args.t_end if args.t_end is not None else probe.numerics.t_end
    H = probe.fluids[0].size[1]
    floor = probe.fluids[0].min[1]
    g = float(np.linalg.norm(probe.gravity))
    rho0 = probe.phases[0].rho0
    scale = rho0 * g * H
    reference = read_reference_csv(data_path(TABLE))

    results = []
    for dx in spacings:
        series = {"t": [], "vmax": [], "vrms": [], "pmax": [], "pmean": [], "corr": [], "gap": []}
        final = {}

        def observe(sim, snap):
            fluid = snap["kind"] == 0
            speed = np.linalg.norm(snap["v"][fluid].astype(np.float64), axis=1)
            y, p = row_profile(snap["x"][fluid, 1].astype(np.float64), snap["p"][fluid].astype(np.float64),
                               sim.params.dx, origin=floor)
            err = (p - rho0 * g * (floor + H - y)) / scale
            series["t"].append(sim.t)
            series["vmax"].append(speed.max())
            series["vrms"].append(math.sqrt(np.mean(speed**2)))
            series["pmax"].append(np.abs(err).max())
            series["pmean"].append(np.abs(err).mean())
            # particle-scale motion: velocity of each particle against its nearest neighbour's
            xf, vf = snap["x"][fluid].astype(np.float64), snap["v"][fluid].astype(np.float64)
            dist, nn = nearest_neighbours(xf, sim.params.dx)
            ok = nn >= 0
            vi, vj = vf[ok], vf[nn[ok]]
            den = math.sqrt(np.sum(vi * vi) * np.sum(vj * vj))
            series["corr"].append(float(np.sum(vi * vj)) / den if den > 0 else math.nan)
            series["gap"].append(dist.min() / sim.params.dx)
            final.update(y=y, p=p, err=err)

        C.log(args, f"dx = {dx:g} m ...")
        overrides = [f"numerics.dx={dx!r}", f"numerics.t_end={t_end!r}", f"output.interval={args.interval!r}",
                     *C.runtime_overrides(args)]
        summary, _ = C.run("hydrostatic.yaml", overrides, observe)
        s = {k: np.array(v) for k, v in series.items()}
        k_worst = int(np.argmax(np.abs(final["err"])))
        late = np.nonzero(s["t"] >= 1.0)[0]  # past the first sloshing
        k_min = int(late[np.argmin(s["vmax"][late])]) if late.size else len(s["t"]) - 1
        k_settle = int(np.argmin(np.abs(s["t"] - 1.0)))
        k_corr = int(k_settle + np.nanargmin(s["corr"][k_settle:]))
        results.append({"dx": dx, "summary": summary, "series": s, "final": dict(final), "k_min": k_min,
                        "k_settle": k_settle, "k_corr": k_corr,
                        "y_worst": float(final["y"][k_worst]), "c0": summary["c0"]})
        C.log(args, f"  {summary['status']}: {summary['steps']} steps, {summary['loop_s']:.0f} s; pressure error "
                    f"max {s['pmax'][-1]:.4f} mean {s['pmean'][-1]:.4f}; speed max {s['vmax'][-1]:.3g} "
                    f"rms {s['vrms'][-1]:.3g} m/s")

    headers = ["dx [m]", "H/dx", *C.RUN_HEADERS, "max abs p error / (rho0 g H)", "mean abs p error / (rho0 g H)",
               "lowest max abs v [m/s] (t)", "max abs v at end [m/s]", "rms abs v at end [m/s]",
               "lowest neighbour velocity correlation (t)", "closest pair at end / dx", "status"]
    rows = []
    for r in results:
        s, sm = r["series"], r["summary"]
        k = r["k_min"]
        rows.append([f"{r['dx']:g}", f"{H / r['dx']:.0f}", *C.run_columns(sm),
                     f"{100 * s['pmax'][-1]:.2f} % (y = {r['y_worst']:.3g})", f"{100 * s['pmean'][-1]:.2f} %",
                     f"{s['vmax'][k]:.2e} ({s['t'][k]:.1f})", f"{s['vmax'][-1]:.2e}", f"{s['vrms'][-1]:.2e}",
                     f"{s['corr'][r['k_corr']]:+.2f} ({s['t'][r['k_corr']]:.1f})", f"{s['gap'][-1]:.2f}", sm["status"]])
    table = C.markdown_table(headers, rows)
    links = figures(args, results, reference, H, floor, scale)
    t_final = results[0]["series"]["t"][-1]
    text = C.header("Hydrostatic tank (Adami, Hu and Adams 2012)", started) + f"""
Scene `configs/hydrostatic.yaml` (tank 2 x 1, water depth H = {H:g}, g = {g:g}, rho0 = {rho0:g},
c0 = 10 sqrt(g H); numerics as in the config, gravity on from t = 0) with `numerics.dx` as
listed, t_end = {t_end:g} s, outputs every {args.interval:g} s. Pressure: averaged over each
lattice row of fluid particles (`analysis.row_profile`) and compared with rho0 g (H - y) at
t = {t_final:g} s, as a fraction of rho0 g H = {scale:g} Pa (the worst row's height in brackets).
Speeds: over all fluid particles at each output. Neighbour velocity correlation: sum of v_i . v_j
over each particle i and its nearest neighbour j, over sqrt(sum v_i . v_i sum v_j . v_j)
(+1: neighbours move together, as in a flow; -1: against each other, a particle-scale mode); closest pair: the
smallest particle distance over dx (1 on the initial lattice).

{table}

![Pressure profile]({links['pressure']})

![Speeds]({links['speed']})

{interpretation(results, H, g)}
"""
    C.publish(args, NAME, text, table)


def interpretation(results, H, g) -> str:
    rs = sorted(results, key=lambda r: -r["dx"])  # coarse to fine
    listing = C.listing
    pmax = [100 * r["series"]["pmax"][-1] for r in rs]
    pmean = [100 * r["series"]["pmean"][-1] for r in rs]
    out = [f"At the end of the run the row-averaged pressure is within {C.span(pmax, '{:.2f}')} % of rho0 g H of "
           f"the hydrostatic line (mean deviation {C.span(pmean, '{:.2f}')} %, coarse to fine dx "
           f"{', '.join(format(r['dx'], 'g') for r in rs)})."]
    if len(rs) > 1:
        decreasing = all(b <= a for a, b in zip(pmax, pmax[1:]))
        out.append(f"The largest deviation {'shrinks' if decreasing else 'does not shrink monotonically'} with "
                   f"refinement ({', '.join(format(v, '.2f') + ' %' for v in pmax)}), in the row at "
                   f"y = {', '.join(format(r['y_worst'], '.3g') for r in rs)}.")
    scale = [g * H / r["c0"] for r in rs]
    vmin = [r["series"]["vmax"][r["k_min"]] for r in rs]
    tmin = [r["series"]["t"][r["k_min"]] for r in rs]
    vend = [r["series"]["vmax"][-1] for r in rs]
    growth = [e / m for e, m in zip(vend, vmin)]
    rel = [v / sc for v, sc in zip(vend, scale)]
    out.append(f"The largest speed falls after the start to {listing(vmin, '.1e')} m/s at t = "
               f"{listing(tmin, '.1f')} s; at the end it is {listing(vend, '.1e')} m/s, i.e. {listing(rel, '.2g')} "
               f"g H / c0 (g H / c0 = {C.span(scale, '{:.3g}')} m/s is the particle speed in a sound wave of "
               f"pressure amplitude rho0 g H).")
    if max(growth) > 3:
        corr = [r["series"]["corr"][r["k_corr"]] for r in rs]
        gap = [r["series"]["gap"][-1] for r in rs]
        out.append(f"So the tank does not stay at rest: after the minimum the speeds grow again, by a factor "
                   f"{listing(growth, '.0f')} by t = {rs[0]['series']['t'][-1]:g} s.")
        if max(corr) < 0.5 and min(gap) < 0.8:
            settle = [r["series"]["corr"][r["k_settle"]] for r in rs]
            t_corr = [r["series"]["t"][r["k_corr"]] for r in rs]
            end = [r["series"]["corr"][-1] for r in rs]
            out.append(f"The growth starts at the particle scale: the velocity correlation of nearest neighbours "
                       f"falls from {listing(settle, '+.2f')} at t = {rs[0]['series']['t'][rs[0]['k_settle']]:.1f} s "
                       f"to {listing(corr, '+.2f')} at t = {listing(t_corr, '.1f')} s "
                       f"and the closest particle pair shrinks to {listing(gap, '.2f')} dx by the end (1 on the "
                       f"initial lattice): the initial square lattice rearranges and particles pair up. At the end "
                       f"the correlation is {listing(end, '+.2f')}.")
        at_min = [100 * r["series"]["pmax"][r["k_min"]] for r in rs]
        out.append(f"The largest row-averaged pressure error was {listing(at_min, '.2f')} % at the speed minimum, "
                   f"against {listing(pmax, '.2f')} % at the end.")
    return " ".join(out)


def figures(args, results, reference, H, floor, scale) -> dict:
    links = {}
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), sharey=True)
    axes[0].plot(reference["p_over_rho_g_H"],
                 reference["y"], "k-", lw=1, label="rho0 g (H - y)")
    for r in results:
        f = r["final"]
        axes[0].plot(f["p"] / scale, f["y"], "o", ms=3, mfc="none", label=f"dx = {r['dx']:g}")
        axes[1].plot(100 * f["err"], f["y"], "-o", ms=2, lw=1, label=f"dx = {r['dx']:g}")
    axes[0].set_xlabel("p / (rho0 g H)")
    axes[0].set_ylabel("y")
    axes[0].legend(fontsize=8)
    axes[1].axvline(0, color="k", lw=0.8)
    axes[1].set_xlabel("(p - rho0 g (H - y)) / (rho0 g H)  [%]")
    axes[1].legend(fontsize=8)
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.set_ylim(floor, floor + H * 1.02)
    fig.suptitle(f"row-averaged pressure at t = {results[0]['series']['t'][-1]:g} s", fontsize=10)
    links["pressure"] = C.save_figure(fig, args, "hydrostatic_pressure.png")

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2))
    for k, r in enumerate(results):
        s = r["series"]
        color = f"C{k}"
        ax.semilogy(s["t"][1:], s["vmax"][1:], "-", color=color, label=f"dx = {r['dx']:g}, max")
        ax.semilogy(s["t"][1:], s["vrms"][1:], "--", color=color, label=f"dx = {r['dx']:g}, rms")
        bx.plot(s["t"][1:], s["corr"][1:], "-", color=color, label=f"dx = {r['dx']:g}, velocity correlation")
        bx.plot(s["t"], s["gap"], ":", color=color, label=f"dx = {r['dx']:g}, closest pair / dx")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("speed [m/s]")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, ncol=2)
    bx.axhline(0, color="k", lw=0.8)
    bx.set_xlabel("t [s]")
    bx.set_ylim(-1.05, 1.05)
    bx.set_title("nearest neighbours", fontsize=10)
    bx.grid(alpha=0.3)
    bx.legend(fontsize=7)
    links["speed"] = C.save_figure(fig, args, "hydrostatic_speed.png")
    return links


if __name__ == "__main__":
    from _common import run_main

    raise SystemExit(run_main(main))

"""Lid-driven square cavity at Re = 100 (configs/lid_driven_cavity.yaml: the lid slides, its particles stay
put) against the centre-line velocities of Ghia, Ghia and Shin (1982), at several resolutions. The SPH
profiles are Shepard interpolations of the particles' velocity on the two centre lines, averaged over the
frames of a window of the steady flow. Writes docs/images/lid_driven_cavity_profiles.png and the
lid_driven_cavity section of docs/validation.md.

    python scripts/validate_lid_driven_cavity.py                  # L/dx = 25, 50, 100
    python scripts/validate_lid_driven_cavity.py --quick          # L/dx = 25 only
    python scripts/validate_lid_driven_cavity.py --resolutions 50 --variant shift=numerics.shifting=6
"""
from __future__ import annotations

import math
import time

import numpy as np

import _common as C
from _common import plt
from sph_taichi.analysis import GHIA, shepard_velocity
from sph_taichi.physics.kernels import get_kernel

NAME = "lid_driven_cavity"
CONFIG = "lid_driven_cavity.yaml"
INSIDE = slice(1, -1)  # Ghia's points without the two on the walls, where the velocity is set


def main(argv=None):
    ap = C.parser(__doc__.split("\n\n")[0])
    from _common import positive
    ap.add_argument("--resolutions", type=positive(int), nargs="+", default=[25, 50, 100],
                    help="particles across the cavity, L/dx (default: 25 50 100)")
    ap.add_argument("--quick", action="store_true", help="L/dx = 25 only, to t = 5 s, the window 4 to 5 s")
    ap.add_argument("--window", default=None, metavar="T0:T1",
                    help="averaging window [s] (default: the config's probe window)")
    ap.add_argument("--variant", action="append", default=[], metavar="LABEL=KEY=VALUE",
                    help="also run every resolution with this override (repeat a label for several keys)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
                    help="an override for every run, e.g. phases.0.mu=0.001 for Re = 1000 (Ghia's tables: 100, 1000)")
    ap.add_argument("--t-end", type=float, default=None, help="simulated time [s] (default: the config's)")
    ap.add_argument("--section", default=NAME, help=f"docs section and figure name (default {NAME})")
    args = ap.parse_args(argv)
    started = time.perf_counter()

    probe = C.load_scene(C.CONFIGS / CONFIG, args.overrides)
    L = probe.domain.max[0] - probe.domain.min[0]
    U = C.sliding_speed(probe, CONFIG)
    nu = probe.phases[0].mu / probe.phases[0].rho0
    re = U * L / nu
    table = [k for k in GHIA if abs(re / k - 1.0) < 0.01]
    if not table:
        ap.error(f"Re = U L / nu = {re:g}: Ghia's tables are for Re = {', '.join(map(str, GHIA))} (set phases.0.mu)")
    G = GHIA[table[0]]
    t_end = probe.numerics.t_end if args.t_end is None else args.t_end
    window = tuple(probe.probes[0].average) if probe.probes and probe.probes[0].average else (0.75 * t_end, t_end)
    if args.quick:
        t_end, window = 5.0, (4.0, 5.0)
    if args.window:
        try:
            window = tuple(float(t) for t in args.window.split(":"))
        except ValueError:
            ap.error(f"--window {args.window!r}: give T0:T1 in seconds")
        if len(window) != 2 or not 0 <= window[0] < window[1] <= t_end:
            ap.error(f"--window {args.window!r}: give 0 <= T0 < T1 <= t_end = {t_end:g} s")
    variants = C.parse_variants(ap, args.variant, {"shipped": []})
    resolutions = [25] if args.quick else args.resolutions
    x0, y0 = probe.domain.min[0], probe.domain.min[1]
    vertical = np.stack([np.full(len(G["y"]), x0 + 0.5 * L), y0 + G["y"] * L], axis=1)
    horizontal = np.stack([x0 + G["x"] * L, np.full(len(G["x"]), y0 + 0.5 * L)], axis=1)
    dense = np.linspace(0.0, 1.0, 101)
    dense_v = np.stack([np.full(dense.size, x0 + 0.5 * L), y0 + dense * L], axis=1)
    dense_h = np.stack([x0 + dense * L, np.full(dense.size, y0 + 0.5 * L)], axis=1)
    kernel = get_kernel(probe.numerics.kernel)

    results = []
    for label, extra in variants.items():
        for n in resolutions:
            dx = L / n
            frames = []

            def observe(sim, snap):
                if window[0] - 1e-9 <= sim.t <= window[1] + 1e-9:
                    fluid = snap["kind"] == 0
                    x = snap["x"][fluid].astype(np.float64)
                    v = snap["v"][fluid].astype(np.float64) / U
                    volume = sim.params.phases[0].mass / snap["rho"][fluid].astype(np.float64)
                    h = sim.params.h
                    frames.append([shepard_velocity(x, v, volume, pts, h, kernel.f_np)
                                   for pts in (vertical, horizontal, dense_v, dense_h)])

            C.log(args, f"{label}: L/dx = {n} ...")
            overrides = [*args.overrides, f"numerics.dx={dx!r}", f"numerics.t_end={t_end!r}", *extra,
                         *C.runtime_overrides(args)]
            summary, _ = C.run(CONFIG, overrides, observe)
            row = {"label": label, "extra": extra, "n": n, "L": L, "summary": summary, "frames": len(frames)}
            if frames:
                mean = [np.mean([f[k] for f in frames], axis=0) for k in range(4)]
                u = mean[0][:, 0]
                v = mean[1][:, 1]
                du = u[INSIDE] - G["u"][INSIDE]
                dv = v[INSIDE] - G["v"][INSIDE]
                row.update(u=u, v=v, u_dense=mean[2][:, 0], v_dense=mean[3][:, 1],
                           err_u=float(np.abs(du).max()), err_v=float(np.abs(dv).max()),
                           rms=float(np.sqrt(np.mean(np.concatenate([du, dv]) ** 2))),
                           u_min=float(np.nanmin(mean[2][:, 0])), v_min=float(np.nanmin(mean[3][:, 1])),
                           v_max=float(np.nanmax(mean[3][:, 1])))
            results.append(row)
            if "rms" in row:
                C.log(args, f"  {summary['status']}: {summary['steps']} steps, {summary['loop_s']:.0f} s; max |u - "
                            f"Ghia| {row['err_u']:.4f}, max |v - Ghia| {row['err_v']:.4f}, RMS {row['rms']:.4f}")
            else:
                C.log(args, f"  {summary['status']} at t = {summary['t']:g} s: no frame in the window")

    headers = ["run", "L/dx", *C.RUN_HEADERS, "frames averaged", "max abs(u - Ghia) / U", "max abs(v - Ghia) / U",
               "RMS of both / U", f"min u / U (Ghia {G['u'].min():.4f})", f"min v / U (Ghia {G['v'].min():.4f})",
               f"max v / U (Ghia {G['v'].max():.4f})", "status"]
    rows = []
    for r in results:
        nums = ["-"] * 6
        if "rms" in r:
            nums = [f"{r[k]:.4f}" for k in ("err_u", "err_v", "rms")] + [f"{r[k]:+.4f}" for k in ("u_min", "v_min",
                                                                                                    "v_max")]
        rows.append([r["label"], str(r["n"]), *C.run_columns(r["summary"]), str(r["frames"]), *nums,
                     r["summary"]["status"]])
    md_table = C.markdown_table(headers, rows)
    order_rows = []
    for label in variants:
        runs = [r for r in results if r["label"] == label and "rms" in r]
        for c, f in zip(runs, runs[1:]):
            order_rows.append([label, f"{c['n']} -> {f['n']}",
                               f"{math.log(c['rms'] / f['rms']) / math.log(f['n'] / c['n']):.2f}"])
    order_table = C.markdown_table(["run", "L/dx", "observed order of the RMS"], order_rows) if order_rows else ""
    link = figure(args, results, window, G, table[0], args.section)
    settings = "; ".join(f"{label}: " + (", ".join(f"`{e}`" for e in [*args.overrides, *extra])
                                         or "the config as shipped") for label, extra in variants.items())
    text = C.header(f"Lid-driven cavity at Re = {table[0]} (Ghia, Ghia and Shin 1982)", started) + f"""
Scene `configs/{CONFIG}` (a square cavity of side L = {L:g} m, the lid sliding along x at U = {U:g} m/s, its
particles staying put (`solids.0.velocity`); nu = {nu:g} m^2/s, so Re = U L / nu = {U * L / nu:g}; no gravity,
no artificial viscosity) with dx = L/N, to t = {t_end:g} s. Settings: {settings}. At every output time in
{window[0]:g} <= t <= {window[1]:g} s the fluid particles' velocity is interpolated onto Ghia's points on the
two centre lines (u on x = L/2, v on y = L/2) by Shepard's normalised sum, sum_b V_b v_b W / sum_b V_b W
(`analysis.shepard_velocity`), and averaged over those frames. The errors are over Ghia's 15 points inside
the cavity (their tables' 17 less the two on the walls), in units of U; the extremes are those of the
interpolated profiles on 101 points along each line (the figure leaves out the points within h of a wall).

{md_table}

{order_table}

![Centre-line profiles]({link})

{interpretation(results, G)}
"""
    C.publish(args, args.section, text, md_table)


def interpretation(results, G) -> str:
    ok = [r for r in results if "rms" in r]
    if not ok:
        return "No run reached the averaging window."
    best = min(ok, key=lambda r: r["rms"])
    out = [f"The closest run is {best['label']} at L/dx = {best['n']}: RMS {best['rms']:.4f} U, largest deviation "
           f"{max(best['err_u'], best['err_v']):.4f} U; its least v and least u are "
           f"{100 * (best['v_min'] / G['v'].min() - 1):+.1f} and "
           f"{100 * (best['u_min'] / G['u'].min() - 1):+.1f} % off Ghia's (positive: a stronger vortex)."]
    for r in ok:
        if r is not best:
            out.append(f"{r['label']} at L/dx = {r['n']}: RMS {r['rms']:.4f} U.")
    return " ".join(out)


def figure(args, results, window, G, re, name) -> str:
    fig, (ax_u, ax_v) = plt.subplots(1, 2, figsize=(11, 4.6))
    dense = np.linspace(0.0, 1.0, 101)
    for k, r in enumerate(r for r in results if "rms" in r):
        label = f"{r['label']}, L/dx = {r['n']}"
        # within h of a wall the support holds walls, whose velocity Shepard's sum leaves out: not drawn
        inside = (dense > r["summary"]["h"] / r["L"]) & (dense < 1.0 - r["summary"]["h"] / r["L"])
        ax_u.plot(r["u_dense"][inside], dense[inside], "-", color=f"C{k}", lw=1.2, label=label)
        ax_v.plot(dense[inside], r["v_dense"][inside], "-", color=f"C{k}", lw=1.2, label=label)
    ax_u.plot(G["u"], G["y"], "ks", ms=4, mfc="none", label="Ghia et al. 1982")
    ax_v.plot(G["x"], G["v"], "ks", ms=4, mfc="none", label="Ghia et al. 1982")
    ax_u.set_xlabel("u / U on x = L/2")
    ax_u.set_ylabel("y / L")
    ax_v.set_xlabel("x / L")
    ax_v.set_ylabel("v / U on y = L/2")
    for ax in (ax_u, ax_v):
        ax.grid(alpha=0.3)
    ax_v.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.suptitle(f"Re = {re}, mean over {window[0]:g} to {window[1]:g} s", fontsize=10)
    return C.save_figure(fig, args, f"{name}_profiles.png")


if __name__ == "__main__":
    from _common import run_main

    raise SystemExit(run_main(main))

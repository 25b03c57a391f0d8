"""Start-up plane Poiseuille flow (configs/poiseuille.yaml) against the series solution at
several resolutions across the channel, and at the config's resolution with h/dx = 1.3 (where
the lattice sum of the viscous term is a few per cent short of its continuum value). Writes
docs/images/poiseuille_*.png and the poiseuille section of docs/validation.md.

    python scripts/validate_poiseuille.py                       # L/dx = 20, 40, 80 and 40 at h/dx = 1.3
    python scripts/validate_poiseuille.py --quick               # L/dx = 20 only
    python scripts/validate_poiseuille.py --resolutions 20 40 --alt-h-over-dx 1.2
"""
from __future__ import annotations

import math
import time

import numpy as np

import _common as C
from _common import plt
from sph_taichi.analysis import data_path, poiseuille_series, read_reference_csv, row_profile

TAUS = (0.0225, 0.045, 0.1125, 0.225, 0.5, 1.0)
COLUMNS: dict[float, str] = {}
CELLS_ALONG_X = 10  # channel length in dx: at least 3 link cells of 2h for h/dx <= 1.5


def _poiseuille_scene(probe, L, nu):
    F = probe.gravity[0]
    return (F * L * L / (8.0 * nu),
            f"(plates at y = 0 and L = {L:g} m, nu = {nu:g} m^2/s, F = {F:g} m/s^2,\nperiodic along x, no "
            f"artificial viscosity)", "divided by F L^2/(8 nu)")


# A start-up flow between two plates, periodic along x, against its series solution: the scene, the
# reference table, the series, the velocity scale and what the scene is, the keys that set the channel's
# length, and the label of the profiles' axis.
POISEUILLE = dict(
    name="poiseuille", config="poiseuille.yaml", table="poiseuille_series_solution_nondim.csv",
    title="Start-up Poiseuille flow (Morris, Fox and Zhu 1997)", series=poiseuille_series, scene=_poiseuille_scene,
    length_keys=("domain.max.0", "solids.0.size.0", "fluids.0.size.0"), ylabel="v / (F L^2 / 8 nu)",
    # a profile too fast everywhere: the steady speed goes as 1/nu
    fast_reading="A speed that is high everywhere is what a viscous term weaker than mu laplacian(v) gives "
                 "(the steady speed goes as 1/nu): the lattice-sum shortfall of the viscous term at this "
                 "h/dx that the config's comment states.")


def main(argv=None, flow=POISEUILLE):
    NAME, TABLE, series_of = flow["name"], flow["table"], flow["series"]
    ap = C.parser((flow.get("doc") or __doc__).split("\n\n")[0])
    from _common import positive
    ap.add_argument("--resolutions", type=positive(int), nargs="+", default=[20, 40, 80],
                    help="particles across the channel, L/dx, at the config's h/dx (default: 20 40 80)")
    ap.add_argument("--quick", action="store_true", help="L/dx = 20 only, no second h/dx run")
    ap.add_argument("--alt-h-over-dx", type=float, default=1.3,
                    help="h/dx of the extra run at the config's resolution (default 1.3; 0: no extra run)")
    ap.add_argument("--interval", type=float, default=0.0025, help="output interval in tau (default 0.0025)")
    ap.add_argument("--precision", choices=("f32", "f64"), default=None, help="numerics.precision (default: config's)")
    args = ap.parse_args(argv)
    started = time.perf_counter()

    probe = C.load_scene(C.CONFIGS / flow["config"])
    L = probe.domain.max[1] - probe.domain.min[1]
    x0 = probe.domain.min[0]
    y0 = probe.domain.min[1]
    nu = probe.phases[0].mu / probe.phases[0].rho0
    vref, scene_text, scaled = flow["scene"](probe, L, nu)
    t_scale = L * L / nu  # t = tau L^2 / nu
    base_h = probe.numerics.h_over_dx
    n_config = round(L / probe.numerics.dx)
    cases = [(n, base_h) for n in ([20] if args.quick else args.resolutions)]
    if args.alt_h_over_dx and not args.quick:
        cases.append((n_config, args.alt_h_over_dx))
    table = read_reference_csv(data_path(TABLE))
    eta_ref = table["eta_y_over_L"]
    COLUMNS.update({float(k[len("vstar_tau_"):]): k for k in table if k.startswith("vstar_tau_")})
    missing = [tau for tau in TAUS if tau not in COLUMNS]
    if missing:
        ap.error(f"{TABLE} has no column for tau = {missing}")
    table_check = max(float(np.abs(table[COLUMNS[tau]] - series_of(eta_ref, tau)).max()) for tau in TAUS)
    steps = [tau / args.interval for tau in TAUS]
    if any(abs(k - round(k)) > 1e-9 for k in steps):
        ap.error(f"--interval {args.interval:g} does not divide every tau of {TAUS}")
    interval = args.interval * t_scale

    results = []
    for n, h_over_dx in cases:
        dx = L / n
        length = CELLS_ALONG_X * dx
        profiles = {}

        def observe(sim, snap):
            for tau in TAUS:
                if abs(sim.t - tau * t_scale) <= 1e-9 * t_scale:
                    fluid = snap["kind"] == 0
                    y, u = row_profile(snap["x"][fluid, 1].astype(np.float64),
                                       snap["v"][fluid, 0].astype(np.float64) / vref, sim.params.dx, origin=y0)
                    profiles[tau] = (y, u, sim.t)

        C.log(args, f"L/dx = {n}, h/dx = {h_over_dx:g} ...")
        overrides = [f"numerics.dx={dx!r}", f"numerics.h_over_dx={h_over_dx!r}",
                     *length_overrides(flow["length_keys"], x0, length),
                     f"output.interval={interval!r}", f"numerics.t_end={max(TAUS) * t_scale!r}",
                     *C.runtime_overrides(args)]
        if args.precision:
            overrides.append(f"numerics.precision={args.precision}")
        summary, _ = C.run(flow["config"], overrides, observe)
        err, err_table, interp, bias = {}, {}, {}, {}
        for tau, (y, u, _) in profiles.items():
            eta = (y - y0) / L
            exact = np.interp(eta, eta_ref, table[column(tau)])
            series = series_of(eta, tau)
            peak = table[column(tau)].max()
            err[tau] = float(np.abs(u - series).max() / peak)
            err_table[tau] = float(np.abs(u - exact).max() / peak)
            interp[tau] = float(np.abs(exact - series).max() / peak)
            bias[tau] = float(np.mean(u - series) / np.mean(series))
        results.append({"n": n, "h_over_dx": h_over_dx, "summary": summary, "profiles": profiles, "err": err,
                        "err_table": err_table, "interp": interp, "bias": bias})
        C.log(args, f"  {summary['status']}: {summary['steps']} steps, {summary['loop_s']:.0f} s; max error / peak "
                    + ", ".join(f"{e:.4f}" for e in err.values()))

    headers = ["L/dx", "h/dx", *C.RUN_HEADERS, *[f"tau = {tau:g}" for tau in TAUS], "max", "status"]

    def error_rows(key, run_columns=True):
        out = []
        for r in results:
            e = r[key]
            out.append([str(r["n"]), f"{r['h_over_dx']:g}", *(C.run_columns(r["summary"]) if run_columns else []),
                        *[f"{100 * e[tau]:.2f} %" if tau in e else "-" for tau in TAUS],
                        f"{100 * max(e.values(), default=math.nan):.2f} %",
                        *([r["summary"]["status"]] if run_columns else [])])
        return out

    text_table = C.markdown_table(headers, error_rows("err"))
    table_table = C.markdown_table(["L/dx", "h/dx", *[f"tau = {tau:g}" for tau in TAUS], "max"],
                                   error_rows("err_table", run_columns=False))
    base = sorted((r for r in results if r["h_over_dx"] == base_h), key=lambda r: r["n"])
    order_rows = []
    for c, f in zip(base, base[1:]):
        ratio = math.log(f["n"] / c["n"])
        orders = [math.log(c["err"][tau] / f["err"][tau]) / ratio if tau in c["err"] and tau in f["err"] else math.nan
                  for tau in TAUS]
        worst = math.log(max(c["err"].values()) / max(f["err"].values())) / ratio
        order_rows.append([f"{c['n']} -> {f['n']}", *[f"{o:.2f}" for o in orders], f"{worst:.2f}"])
    order_table = (C.markdown_table(["L/dx", *[f"tau = {tau:g}" for tau in TAUS], "max"], order_rows)
                   if order_rows else "")
    worst_interp = 100 * max(max(r["interp"].values()) for r in results)
    links = figures(args, results, table, base, L, y0, flow)
    keys = ", ".join(f"`{k}`" for k in flow["length_keys"])
    text = C.header(flow["title"], started) + f"""
Scene `configs/{flow['config']}` {scene_text} with dx = L/N, the channel {CELLS_ALONG_X} dx long
({keys}), outputs every {interval:g} s so that
they fall on tau = nu t / L^2 = {', '.join(format(t, 'g') for t in TAUS)}. The x velocity,
averaged over each lattice row (`analysis.row_profile`), is {scaled} and compared
with the series solution at the rows' heights; the error is the largest deviation over the
rows divided by the peak of the series profile at that tau. The series is
`analysis.{series_of.__name__}`, which reproduces the table
`../shared/data/{TABLE}` at its points to {table_check:.1e} (of a peak of 1).

{text_table}

The same against the table interpolated linearly to the rows (its points are 0.025 L apart, so
for rows between them the interpolation itself is off by up to {worst_interp:.2f} % of the peak,
near the walls at early times, and these numbers mix that in):

{table_table}

Observed order of convergence, log(e_coarse/e_fine)/log(N_fine/N_coarse), at h/dx = {base_h:g}:

{order_table}

![Profiles]({links['profiles']})

![Errors]({links['errors']})

{interpretation(results, base, base_h, flow)}
"""
    C.publish(args, NAME, text, "\n\n".join(t for t in (text_table, order_table, table_table) if t))


def length_overrides(keys, x0: float, length: float) -> list[str]:
    """Overrides that make the periodic channel ``length`` long: the domain's end at x0 + length, and every
    solid's and fluid block's size along x."""
    return [f"{key}={(x0 if key.startswith('domain.max') else 0.0) + length!r}" for key in keys]


def column(tau: float) -> str:
    """The series table's column for ``tau`` (vstar_tau_<tau>)."""
    return COLUMNS[tau]


def interpretation(results, base, base_h, flow=POISEUILLE) -> str:
    listing = C.listing

    def order(c, f, tau):
        return math.log(c["err"][tau] / f["err"][tau]) / math.log(f["n"] / c["n"])

    first, last = min(TAUS), max(TAUS)
    out = []
    if base:
        worst = [100 * max(r["err"].values()) for r in base]
        ns = listing([r["n"] for r in base], "d")
        at = [max(r["err"], key=r["err"].get) for r in base]
        out.append(f"At h/dx = {base_h:g} the largest profile error is {listing(worst, '.2f')} % of the peak at "
                   f"L/dx = {ns} (at tau = {listing(at, 'g')}).")
        pairs = list(zip(base, base[1:]))
        if pairs:
            orders = [order(c, f, first) for c, f in pairs]
            out.append(f"At tau = {first:g} the error falls at observed orders {listing(orders, '.2f')} "
                       f"(L/dx {', '.join(str(c['n']) + ' -> ' + str(f['n']) for c, f in pairs)}).")
            tail = [100 * r["err"][last] for r in base]
            late = [order(c, f, last) for c, f in pairs]
            if tail[-1] > 0.75 * tail[-2]:  # it falls by less than a quarter at the last refinement
                bias_end = [100 * r["bias"][last] for r in base]
                out.append(f"The late profiles do not converge: at tau = {last:g} the error is "
                           f"{listing(tail, '.2f')} % and the mean speed is {listing(bias_end, '+.2f')} % off the "
                           f"series; refining dx at fixed h/dx does not reduce this small remainder.")
            else:
                out.append(f"At tau = {last:g} the error is {listing(tail, '.2f')} %, falling at observed orders "
                           f"{listing(late, '.2f')}.")
    alt = [r for r in results if r["h_over_dx"] != base_h]
    for r in alt:
        b = r["bias"][last]
        same = [q for q in base if q["n"] == r["n"]]
        ref = f" (against {100 * same[0]['err'][last]:.2f} % at h/dx = {base_h:g})" if same else ""
        out.append(f"With h/dx = {r['h_over_dx']:g} at L/dx = {r['n']} the profile at tau = {last:g} is "
                   f"{abs(100 * b):.1f} % {'faster' if b > 0 else 'slower'} than the series on average and its "
                   f"largest error is {100 * r['err'][last]:.2f} % of the peak{ref}.")
        worst = max(r["err"], key=r["err"].get)
        if worst != last:
            ref = f" (against {100 * same[0]['err'][worst]:.2f} % at h/dx = {base_h:g})" if same else ""
            out.append(f"Its largest error over the times is {100 * r['err'][worst]:.2f} % at tau = {worst:g}{ref}.")
        if b > 0 and flow.get("fast_reading"):
            out.append(flow["fast_reading"])
        if flow.get("alt_reading"):
            out.append(flow["alt_reading"])
    return " ".join(out)


def figures(args, results, table, base, L, y0, flow=POISEUILLE) -> dict:
    links = {}
    ncol = 2
    nrow = math.ceil(len(results) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(10, 3.8 * nrow), sharex=True, sharey=True, squeeze=False)
    for ax, r in zip(axes.flat, results):
        for k, tau in enumerate(TAUS):
            ax.plot(table["eta_y_over_L"], table[column(tau)], "-", color=f"C{k}", lw=1,
                    label=f"tau = {tau:g}")
            if tau in r["profiles"]:
                y, u, _ = r["profiles"][tau]
                ax.plot((y - y0) / L, u, "o", color=f"C{k}", ms=3, mfc="none")
        ax.set_title(f"L/dx = {r['n']}, h/dx = {r['h_over_dx']:g}", fontsize=10)
        ax.grid(alpha=0.3)
    for ax in axes.flat[len(results):]:
        ax.set_visible(False)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=8, title="lines: series\nmarkers: SPH", title_fontsize=8,
               loc="center left", bbox_to_anchor=(0.91, 0.5))
    for ax in axes.flat[:len(results)]:
        ax.tick_params(labelbottom=True)
        ax.set_xlabel("y / L")
    for ax in axes[:, 0]:
        ax.set_ylabel(flow["ylabel"])
    fig.subplots_adjust(hspace=0.3)  # room for the upper row's x labels under their titles
    links["profiles"] = C.save_figure(fig, args, f"{flow['name']}_profiles.png")

    fig, ax = plt.subplots(figsize=(6, 4.2))
    if base:
        n = np.array([r["n"] for r in base], float)
        for k, tau in enumerate(TAUS):
            e = [r["err"].get(tau, math.nan) for r in base]
            ax.loglog(n, e, "o-", color=f"C{k}", label=f"tau = {tau:g}")
        e0 = max(base[0]["err"].values())
        for p, style in ((1, ":"), (2, "--")):
            ax.loglog(n, e0 * (n / n[0]) ** -p, "k" + style, lw=0.8, label=f"order {p}")
    for r in results:
        if not base or r["h_over_dx"] != base[0]["h_over_dx"]:
            for k, tau in enumerate(TAUS):
                if tau in r["err"]:
                    ax.loglog([r["n"]], [r["err"][tau]], "x", color=f"C{k}", ms=8,
                              label=f"h/dx = {r['h_over_dx']:g} (x)" if k == 0 else None)
    ns = sorted({r["n"] for r in results})
    ax.set_xticks(ns)
    ax.set_xticklabels([str(v) for v in ns])
    ax.minorticks_off()
    ax.set_xlabel("L/dx")
    ax.set_ylabel("max |error| / peak")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5))
    links["errors"] = C.save_figure(fig, args, f"{flow['name']}_errors.png")
    return links


if __name__ == "__main__":
    from _common import run_main

    raise SystemExit(run_main(main))

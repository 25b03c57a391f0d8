"""diagnostics.png: a run's history at a glance, drawn from OUT/diagnostics.csv.

Six panels against the simulated time: kinetic energy, largest speed, largest density error (with the guard's
band), each phase's mass against its start, the mean time step between rows (with the share of the steps each
limit set) and the active particle count. Stage switches are dotted lines; an unstable end is a red line at the
time the guard fired. A run draws it when it ends (also after an unstable end, an error or a first Ctrl-C; not
after a second, which asks to stop at once); ``python -m sph_taichi plot OUT`` draws it again, and while a run
holds the folder draws diagnostics_preview.png beside it from the rows written so far. Only rows written whole
are drawn.
"""
from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path

from ..config.loader import ConfigError
from .logs import csv_rows, replacing

NAME = "diagnostics.png"
PREVIEW = "diagnostics_preview.png"  # what plot draws while a run holds the folder


def _parser():
    from ..cli import _Parser

    p = _Parser(prog="python -m sph_taichi plot", description="Draw a run's diagnostics.csv (energy, speed, "
                "density error, masses, time step, particles against time) into OUT/diagnostics.png; a running "
                "run's rows so far into OUT/diagnostics_preview.png.")
    p.add_argument("out", help="the run's folder")
    p.add_argument("--output", help="image file to write, in the run folder unless given as an absolute path, as "
                   "render's --output (.png, .pdf, .svg; default diagnostics.png, or diagnostics_preview.png while "
                   "the run is going)")
    return p


def _read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


TEXT_COLUMNS = ("stage", "dt_limit")


def _columns(folder: Path) -> dict[str, list]:
    """diagnostics.csv's complete rows with a time, by column: the text of the text columns, numbers elsewhere (NaN
    for a cell that is not one)."""
    head, rows = csv_rows(folder / "diagnostics.csv")
    if "t" not in head:
        return {}
    cols: dict[str, list] = {k: [] for k in head}
    for r in rows:
        try:
            float(r[head.index("t")])
        except ValueError:
            continue
        for k, v in zip(head, r):
            if k in TEXT_COLUMNS:
                cols[k].append(v)
                continue
            try:
                cols[k].append(float(v))
            except ValueError:
                cols[k].append(float("nan"))
    return cols


def mean_time_steps(t, steps):
    """(t at the end of each interval between rows, the mean time step in it) over the intervals in which steps
    were taken. A row's own dt is the step cut short to land on the output time, so it says little."""
    import numpy as np

    t, steps = np.asarray(t, float), np.asarray(steps, float)
    made = np.diff(steps)
    good = made > 0
    return t[1:][good], np.diff(t)[good] / made[good]


def _log_if_wide(ax, values) -> None:
    """A log axis for positive values that span more than a factor of 20 (a narrower range reads better
    linear)."""
    import numpy as np

    v = np.asarray(values, float)
    v = v[np.isfinite(v) & (v > 0)]
    if len(v) and v.max() > 20.0 * v.min():
        ax.set_yscale("log")


def plot_diagnostics(folder: Path, path: Path | None = None, note: str | None = None) -> Path | None:
    """Draw ``folder``'s diagnostics into ``path`` (default folder/diagnostics.png), written whole or not at all;
    None when there is no complete row to draw. ``note`` goes into the title (e.g. that the run is still going)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    folder = Path(folder)
    cols = _columns(folder)
    if not cols.get("t"):
        return None
    path = Path(path) if path is not None else folder / NAME
    params = _read_json(folder / "params.json")
    summary = _read_json(folder / "summary.json")
    t = np.asarray(cols["t"], float)
    per_length = " per m of depth" if params.get("dim") == 2 else ""

    mark = {"marker": ".", "ms": 4} if len(t) < 30 else {}  # a line of one or two rows would not show
    fig, axs = plt.subplots(3, 2, figsize=(11, 8.5), sharex=True)
    ax = axs[0, 0]
    ax.plot(t, cols.get("kinetic_energy", [np.nan] * len(t)), color="tab:blue", **mark)
    ax.set_ylabel(f"kinetic energy (J{per_length})")
    ax = axs[0, 1]
    ax.plot(t, cols.get("max_speed", [np.nan] * len(t)), color="tab:blue", **mark)
    if isinstance(params.get("u_ref"), (int, float)) and math.isfinite(params["u_ref"]) and params["u_ref"] > 0:
        ax.axhline(params["u_ref"], ls="--", color="gray", lw=0.8, label=f"u_ref = {params['u_ref']:.3g} m/s")
        ax.legend(fontsize=8)
    ax.set_ylabel("largest fluid speed (m/s)")

    ax = axs[1, 0]
    err = np.asarray(cols.get("max_density_error", [np.nan] * len(t)), float)
    ax.plot(t, err, color="tab:blue", **mark)
    shown = list(err)
    bands: dict[tuple, list[str]] = {}  # each phase's band (its own, or the guard's), the phases that have it
    for ph in params.get("phases") or [{}]:
        band = ph.get("density_band") or params.get("density_band")
        if isinstance(band, list) and len(band) == 2:
            bands.setdefault((float(band[0]), float(band[1])), []).append(str(ph.get("name", "")))
    for ((lo, hi), names), colour in zip(bands.items(), ("tab:red", "tab:purple", "tab:brown", "tab:olive")):
        who = f" ({', '.join(names)})" if len(bands) > 1 else ""  # the guard fires at either end of a band
        ax.axhline(hi - 1.0, ls="--", lw=0.8, color=colour, label=f"guard{who}: rho/rho0 = {hi:g}")
        if not np.isclose(1.0 - lo, hi - 1.0):
            ax.axhline(1.0 - lo, ls=":", lw=0.8, color=colour, label=f"guard{who}: rho/rho0 = {lo:g}")
        shown += [hi - 1.0, 1.0 - lo]
    if bands:
        ax.legend(fontsize=7)
    _log_if_wide(ax, shown)
    ax.set_ylabel("largest |rho/rho0 - 1| of the fluid")

    ax = axs[1, 1]
    drew, none = False, []
    for k in cols:
        if k.startswith("mass_"):
            m = np.asarray(cols[k], float)
            if len(m) and m[0] > 0:
                ax.plot(t, 100.0 * (m / m[0] - 1.0), label=k[len("mass_"):], **mark)
                drew = True
            else:
                none.append(k[len("mass_"):])
    if drew:
        ax.legend(fontsize=8)
    if none:
        ax.text(0.02, 0.04, f"none at the start: {', '.join(none)}", transform=ax.transAxes, fontsize=8,
                color="gray")
    ax.set_ylabel("phase mass against the start (%)")

    ax = axs[2, 0]
    at, mean_dt = mean_time_steps(t, cols.get("step", [np.nan] * len(t)))
    if len(at):
        ax.step(at, mean_dt, where="pre", color="tab:blue", **(mark or {"lw": 1.0}))
        _log_if_wide(ax, mean_dt)
    counts = summary.get("dt_limit_counts")
    if isinstance(counts, dict) and sum(counts.values()) > 0:
        total = sum(counts.values())
        said = ", ".join(f"{k} {100 * v / total:.0f} %" if v >= 0.005 * total else f"{k} {v:,} steps"
                         for k, v in counts.items() if v)
        ax.text(0.02, 0.04, f"steps set by: {said}", transform=ax.transAxes, fontsize=8, color="gray")
    ax.set_ylabel("mean time step between rows (s)")
    ax.set_xlabel("t (s)")
    ax = axs[2, 1]
    ax.plot(t, cols.get("n_active", [np.nan] * len(t)), color="tab:blue", **mark)
    ax.set_ylabel("active particles")
    ax.set_xlabel("t (s)")

    events = summary.get("stages")
    if isinstance(events, list) and all(isinstance(e, dict) and "t" in e for e in events):
        switches = [(float(e["t"]), str(e.get("stage", ""))) for e in events]
    else:  # a summary that says nothing yet (a run going): the first row of each new stage
        stages = [str(v) for v in cols.get("stage", [])]
        switches = [(t[i], stages[i]) for i in range(1, len(stages)) if stages[i] != stages[i - 1]]
    fired = None
    if summary.get("status") == "unstable":
        fired = (summary.get("unstable") or {}).get("t", summary.get("t"))
    for a in axs.flat:
        a.grid(alpha=0.3)
        for ts, name in switches:
            a.axvline(ts, ls=":", color="gray", lw=0.9)
        if isinstance(fired, (int, float)):
            a.axvline(fired, color="tab:red", lw=1.0)
    for ts, name in switches:
        axs[0, 0].annotate(f"stage {name}", (ts, 1.0), xycoords=("data", "axes fraction"), fontsize=7,
                           rotation=90, va="top", ha="right", color="gray")

    scene = params.get("scene") or folder.name
    status = summary.get("status")
    said = {None: "no summary", "running": "running"}.get(status, status)
    step = cols["step"][-1] if cols.get("step") else float("nan")
    title = f"{scene}: {said}, t = {t[-1]:.6g} s" + (f", step {int(step):,}" if np.isfinite(step) else "")
    if isinstance(fired, (int, float)):
        title += f"; unstable at t = {fired:.6g} s (red line)"
    if note:
        title += f" ({note})"
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    # a name of this process's own (a preview may be drawn beside the run); the suffix names the format
    try:
        with replacing(path, path.with_name(f"{path.stem}.{os.getpid()}.part{path.suffix}")) as tmp:
            fig.savefig(tmp, dpi=90)
    finally:
        plt.close(fig)
    return path


def plot_after_run(folder: Path) -> None:
    """diagnostics.png at the end of a run or resume; a failure to draw it (no matplotlib on this machine, a full
    disk) is a warning, never the run's failure."""
    try:
        plot_diagnostics(folder)
        (Path(folder) / PREVIEW).unlink(missing_ok=True)  # a preview drawn while the run went
    except Exception as exc:  # the run's results stand without the picture
        print(f"warning: {Path(folder) / NAME} not drawn ({type(exc).__name__}: {exc})", file=sys.stderr)


def cmd_plot(argv: list[str]) -> int:
    from .lock import holder

    args = _parser().parse_args(argv)
    out = Path(args.out)
    if not out.is_dir():
        raise ConfigError([f"{out}: no such run folder"])
    if not (out / "diagnostics.csv").is_file():
        raise ConfigError([f"{out}: no diagnostics.csv, so not a run folder or a run that wrote no output yet"])
    target = Path(args.output) if args.output else None
    if target is not None and not target.is_absolute():  # in the run folder, as render's --output
        target = out / target
    if target is not None and target.suffix.lower() not in (".png", ".pdf", ".svg"):
        raise ConfigError([f"--output {args.output}: the name must end in .png, .pdf or .svg"])
    if target is not None and not target.parent.is_dir():
        raise ConfigError([f"--output {args.output}: no folder {target.parent}"])
    busy = holder(out)
    said = _read_json(out / "summary.json").get("status")
    if busy:  # the run draws diagnostics.png itself when it ends: a preview goes beside it
        note = "preview, the run is still going"
        target = target or out / PREVIEW
    elif said in (None, "running"):
        note = f"summary.json says {said or 'nothing'}, but no process holds the folder: killed?"
    else:
        note = None
    try:
        drawn = plot_diagnostics(out, target, note=note)
    except ImportError as exc:
        print(f"plot: matplotlib is needed to draw ({exc}); pip install matplotlib", file=sys.stderr)
        return 1
    if drawn is None:
        raise ConfigError([f"{out}/diagnostics.csv: no complete row with a time to draw yet"])
    print(f"{drawn}" + (f" (the rows written so far; the run is still going: {busy})" if busy else
                        f" ({note})" if note else ""))
    return 0

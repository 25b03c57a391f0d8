"""Measurements on particle snapshots and comparisons with published data, shared by the
tests and the validation scripts: reference CSV files, the dam-break surge front, profiles.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

DATA_DIR = Path(__file__).resolve().parent.parent.parent / "shared" / "data"


def data_path(name: str) -> Path:
    """A file of the reference data folder (``../shared/data`` beside the project)."""
    return DATA_DIR / name


def read_reference_csv(path) -> dict[str, np.ndarray]:
    """A reference table (``#`` comment lines, one header row) as named float columns."""
    with open(path, newline="") as fh:
        rows = [r for r in csv.reader(line for line in fh if not line.startswith("#")) if r]
    header, body = rows[0], rows[1:]
    out = {}
    for k, name in enumerate(header):
        try:
            out[name] = np.array([float(r[k]) for r in body])
        except ValueError:
            out[name] = np.array([r[k] for r in body])
    return out


# ---------------------------------------------------------------------------- dam break
def surge_front(snap: dict, dx: float, wall_x: float = 0.0, floor_y: float = 0.0, layer: float = 3.0) -> float:
    """Front position: the largest x reached by water on the floor (particles within
    ``layer`` dx of the floor), plus half a spacing for the particle's own extent."""
    fluid = snap["kind"] == 0
    x = snap["x"][fluid]
    low = x[:, 1] < floor_y + layer * dx
    if not low.any():
        return math.nan
    return float(x[low, 0].max() + 0.5 * dx - wall_x)


def column_height(snap: dict, dx: float, wall_x: float = 0.0, band: float = 2.0) -> float:
    """Residual column height at the back wall: highest water within ``band`` dx of it."""
    fluid = snap["kind"] == 0
    x = snap["x"][fluid]
    near = x[:, 0] < wall_x + band * dx
    return float(x[near, 1].max() + 0.5 * dx) if near.any() else math.nan


def front_error(times, fronts, a: float, g: float = 9.81, table: dict | None = None,
                t_range=(0.8, 3.3), max_shift: float = 0.5) -> dict:
    """RMS relative error of Z = front/a against Martin and Moyce's Table 2 (T = t sqrt(2g/a)),
    unshifted and with the best time shift in [-max_shift, max_shift] (shift > 0: SPH ahead)."""
    if table is None:
        table = read_reference_csv(data_path("martin_moyce_1952_n2_2_a2.25in_front_table2.csv"))
    T_ref, Z_ref = table["T_n_t_sqrt_g_over_a"], table["Z_x_over_a"]
    sel = (T_ref >= t_range[0]) & (T_ref <= t_range[1])
    T_ref, Z_ref = T_ref[sel], Z_ref[sel]
    T = np.asarray(times) * math.sqrt(2.0 * g / a)
    Z = np.asarray(fronts) / a

    def rms(shift):
        Zs = np.interp(T_ref - shift, T, Z)  # SPH at T - shift matches the experiment at T
        return float(np.sqrt(np.mean(((Zs - Z_ref) / Z_ref) ** 2)))

    shifts = np.linspace(-max_shift, max_shift, 201)
    errs = np.array([rms(s) for s in shifts])
    k = int(np.argmin(errs))
    return {"rms": rms(0.0), "rms_shifted": float(errs[k]), "shift": float(shifts[k]),
            "T_ref": T_ref, "Z_ref": Z_ref, "T": T, "Z": Z}


# ---------------------------------------------------------------------------- profiles
def row_profile(y: np.ndarray, u: np.ndarray, dx: float, origin: float = 0.0):
    """Mean of u over each lattice row (rows at origin + (k + 1/2) dx)."""
    rows = np.round((y - origin) / dx - 0.5).astype(int)
    keys = np.unique(rows)
    yy = np.array([y[rows == k].mean() for k in keys])
    uu = np.array([u[rows == k].mean() for k in keys])
    return yy, uu


def poiseuille_series(eta, tau, terms: int = 200) -> np.ndarray:
    """Start-up plane Poiseuille flow, v / (F L^2 / (8 nu)) at eta = y/L and tau = nu t / L^2
    (Morris, Fox and Zhu 1997)."""
    eta = np.asarray(eta, float)
    steady = 4.0 * eta * (1.0 - eta)
    s = np.zeros_like(eta)
    for n in range(terms):
        k = 2 * n + 1
        s += 32.0 / (math.pi**3 * k**3) * np.sin(math.pi * k * eta) * math.exp(-(k * math.pi) ** 2 * tau)
    return steady - s


# ---------------------------------------------------------------------------- interfaces
def interface_heights(snap: dict, dx: float, heavy: int = 0, x_range=None, bin_width: float = 2.0):
    """Height of the heavy phase's top along x: the highest heavy particle in bins of
    ``bin_width`` dx (bins narrower than 2 dx catch lattice gaps, not the interface)."""
    fluid = (snap["kind"] == 0) & (snap["phase"] == heavy)
    x = snap["x"][fluid]
    lo, hi = x_range if x_range is not None else (x[:, 0].min(), x[:, 0].max() + 1e-12)
    edges = np.arange(lo, hi + bin_width * dx * 0.5, bin_width * dx)
    idx = np.digitize(x[:, 0], edges) - 1
    centres, tops = [], []
    for k in range(len(edges) - 1):
        sel = idx == k
        if sel.any():
            centres.append(0.5 * (edges[k] + edges[k + 1]))
            tops.append(x[sel, 1].max())
    return np.array(centres), np.array(tops)


def mixed_particles(snap: dict, y_interface: float, dx: float, heavy: int = 0, light: int = 1) -> int:
    """Particles on the wrong side of a flat interface by more than dx: light below, heavy above."""
    fluid = snap["kind"] == 0
    y = snap["x"][:, 1]
    return int(np.sum(fluid & (snap["phase"] == light) & (y < y_interface - dx))
               + np.sum(fluid & (snap["phase"] == heavy) & (y > y_interface + dx)))


# ---------------------------------------------------------------------------- documents
def write_doc_section(path, name: str, text: str, title: str | None = None) -> None:
    """Replace the block between ``<!-- name:begin -->`` and ``<!-- name:end -->`` of a
    Markdown file with ``text`` (appending the block, or creating the file, if missing), so
    that each script owns its section and the others stay as they are."""
    path = Path(path)
    begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
    old = path.read_text() if path.is_file() else (title or "")
    block = f"{begin}\n{text.rstrip()}\n{end}"
    if begin in old and end in old:
        head, rest = old.split(begin, 1)
        _, tail = rest.split(end, 1)
        new = head + block + tail
    else:
        new = old.rstrip() + ("\n\n" if old.strip() else "") + block + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(new)

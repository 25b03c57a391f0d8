"""Measurements on particle snapshots and comparisons with published data, shared by the
tests and the validation scripts: reference CSV files, the dam-break surge front, profiles.
"""
from __future__ import annotations

import csv
import math
import os
from pathlib import Path

import numpy as np

# the published reference data: ../shared/data beside the project, or the folder SPH_TAICHI_DATA names
DATA_DIR = Path(os.environ.get("SPH_TAICHI_DATA") or Path(__file__).resolve().parent.parent.parent / "shared" / "data")


class ReferenceDataMissing(FileNotFoundError):
    """A reference table that is not in the data folder (a checkout without ../shared beside it)."""


def data_path(name: str) -> Path:
    """A file of the reference data folder (``../shared/data`` beside the project, or ``$SPH_TAICHI_DATA``);
    ReferenceDataMissing, saying where it was looked for, if it is not there."""
    path = DATA_DIR / name
    if not path.is_file():
        raise ReferenceDataMissing(f"the reference table {name} is not in {DATA_DIR}: the published data lies in "
                                   f"../shared/data beside the project; set SPH_TAICHI_DATA to the folder that "
                                   f"holds it")
    return path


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


def column_height(snap: dict, dx: float, wall_x: float = 0.0, band: float = 2.0, floor_y: float = 0.0,
                  max_gap: float | None = None) -> float:
    """Residual column height at the back wall: highest water within ``band`` dx of it, plus
    half a spacing. With ``max_gap`` (in dx) only the water that is continuous from the floor
    counts: particles above the first vertical gap wider than ``max_gap`` dx (drops left on
    the wall, splashes) are left out."""
    fluid = snap["kind"] == 0
    x = snap["x"][fluid]
    near = x[:, 0] < wall_x + band * dx
    if not near.any():
        return math.nan
    y = np.sort(x[near, 1])
    if max_gap is not None:
        if y[0] - floor_y > max_gap * dx:
            return 0.0
        gaps = np.nonzero(np.diff(y) > max_gap * dx)[0]
        if gaps.size:
            y = y[: gaps[0] + 1]
    return float(y[-1] + 0.5 * dx - floor_y)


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


def height_error(times, heights, a: float, g: float = 9.81, table: dict | None = None,
                 tau_max: float = 2.5, shift_tau: float = 0.0) -> dict:
    """Largest deviation of H = eta/(2a) from Martin and Moyce's Table 6 (tau = t sqrt(g/a))
    over the table points with tau <= ``tau_max`` that the run covers. ``shift_tau`` > 0
    compares the run at tau - shift_tau with the experiment at tau (as in front_error)."""
    if table is None:
        table = read_reference_csv(data_path("martin_moyce_1952_n2_2_a2.25in_height_table6.csv"))
    tau_ref, H_ref = table["tau_t_sqrt_g_over_a"], table["H_eta_over_n2a"]
    tau = np.asarray(times) * math.sqrt(g / a)
    H = np.asarray(heights) / (2.0 * a)
    sel = (tau_ref <= tau_max) & (tau_ref - shift_tau >= tau.min()) & (tau_ref - shift_tau <= tau.max())
    dev = np.interp(tau_ref[sel] - shift_tau, tau, H) - H_ref[sel]
    k = int(np.argmax(np.abs(dev))) if dev.size else 0
    return {"max_abs": float(np.abs(dev).max()) if dev.size else math.nan,
            "tau_at_max": float(tau_ref[sel][k]) if dev.size else math.nan,
            "deviation": dev, "tau_ref": tau_ref[sel], "H_ref": H_ref[sel], "tau": tau, "H": H}


# ---------------------------------------------------------------------------- profiles
def row_profile(y: np.ndarray, u: np.ndarray, dx: float, origin: float = 0.0):
    """Mean of u over each lattice row (rows at origin + (k + 1/2) dx)."""
    rows = np.round((y - origin) / dx - 0.5).astype(int)
    keys = np.unique(rows)
    yy = np.array([y[rows == k].mean() for k in keys])
    uu = np.array([u[rows == k].mean() for k in keys])
    return yy, uu


def nearest_neighbours(x: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Distance to and index of each point's nearest other point, searched in the 3^d
    cells of size ``cell`` around it (inf and -1 where none is that close)."""
    x = np.asarray(x, float)
    n, dim = x.shape
    c = np.floor((x - x.min(axis=0)) / cell).astype(np.int64) + 1
    shape = tuple(c.max(axis=0) + 2)
    key = np.ravel_multi_index(c.T, shape)
    order = np.argsort(key, kind="stable")
    ks = key[order]
    counts = np.bincount(key, minlength=int(np.prod(shape)))
    start = np.concatenate(([0], np.cumsum(counts)[:-1]))
    table = np.full((counts.size, max(int(counts.max()), 1)), -1, dtype=np.int64)
    table[ks, np.arange(n) - start[ks]] = order
    offsets = np.array(np.meshgrid(*[[-1, 0, 1]] * dim, indexing="ij")).reshape(dim, -1).T
    cand = np.concatenate([table[np.ravel_multi_index((c + o).T, shape)] for o in offsets], axis=1)
    d2 = np.sum((x[:, None, :] - x[np.maximum(cand, 0)]) ** 2, axis=2)
    d2[(cand < 0) | (cand == np.arange(n)[:, None])] = np.inf
    k = np.argmin(d2, axis=1)
    dist = np.sqrt(d2[np.arange(n), k])
    return dist, np.where(np.isfinite(dist), cand[np.arange(n), k], -1)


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


def couette_series(eta, tau, terms: int = 400) -> np.ndarray:
    """Start-up plane Couette flow, v / V0 at eta = y/L and tau = nu t / L^2: the plate at y = 0 at rest,
    the one at y = L moving at V0 from t = 0 (Morris, Fox and Zhu 1997)."""
    eta = np.asarray(eta, float)
    s = eta.copy()
    for n in range(1, terms + 1):
        s += 2.0 / (n * math.pi) * (-1) ** n * np.sin(n * math.pi * eta) * math.exp(-(n * math.pi) ** 2 * tau)
    return s


def couette_two_layer(y, depth: float, mu_lower: float, mu_upper: float, L: float, V0: float) -> np.ndarray:
    """Steady plane Couette flow of two layers, the lower (viscosity mu_lower) ``depth`` deep on a plate at rest,
    the upper (mu_upper) under a plate at y = L sliding at V0: one shear stress tau = V0 / (depth / mu_lower +
    (L - depth) / mu_upper) in both, so the velocity is linear in each, with slope tau / mu [m/s]."""
    y = np.asarray(y, float)
    tau = V0 / (depth / mu_lower + (L - depth) / mu_upper)
    return np.where(y < depth, tau * y / mu_lower, tau * depth / mu_lower + tau * (y - depth) / mu_upper)


# Lid-driven square cavity: the velocity along the two centre lines of the multigrid solutions of Ghia, Ghia
# and Shin (1982), J. Comput. Phys. 48, 387-411, Tables I and II (129 x 129 grid at Re = U L / nu = 100 and
# 1000), in units of the lid speed U and the side L: u along the vertical line x = L/2 at heights y, and v
# along the horizontal line y = L/2 at abscissae x.
_GHIA_Y = np.array([1.0000, 0.9766, 0.9688, 0.9609, 0.9531, 0.8516, 0.7344, 0.6172, 0.5000, 0.4531, 0.2813,
                    0.1719, 0.1016, 0.0703, 0.0625, 0.0547, 0.0000])
_GHIA_X = np.array([1.0000, 0.9688, 0.9609, 0.9531, 0.9453, 0.9063, 0.8594, 0.8047, 0.5000, 0.2344, 0.2266,
                    0.1563, 0.0938, 0.0781, 0.0703, 0.0625, 0.0000])
GHIA = {
    100: {"y": _GHIA_Y, "x": _GHIA_X,
          "u": np.array([1.00000, 0.84123, 0.78871, 0.73722, 0.68717, 0.23151, 0.00332, -0.13641, -0.20581,
                         -0.21090, -0.15662, -0.10150, -0.06434, -0.04775, -0.04192, -0.03717, 0.00000]),
          "v": np.array([0.00000, -0.05906, -0.07391, -0.08864, -0.10313, -0.16914, -0.22445, -0.24533, 0.05454,
                         0.17527, 0.17507, 0.16077, 0.12317, 0.10890, 0.10091, 0.09233, 0.00000])},
    1000: {"y": _GHIA_Y, "x": _GHIA_X,
           "u": np.array([1.00000, 0.65928, 0.57492, 0.51117, 0.46604, 0.33304, 0.18719, 0.05702, -0.06080,
                          -0.10648, -0.27805, -0.38289, -0.29730, -0.22220, -0.20196, -0.18109, 0.00000]),
           "v": np.array([0.00000, -0.21388, -0.27669, -0.33714, -0.39188, -0.51550, -0.42665, -0.31966, 0.02526,
                          0.32235, 0.33075, 0.37095, 0.32627, 0.30353, 0.29012, 0.27485, 0.00000])},
}


def shepard_velocity(x: np.ndarray, v: np.ndarray, volume: np.ndarray, points: np.ndarray, h: float,
                     kernel_f) -> np.ndarray:
    """The particles' velocity at ``points``, sum_b V_b v_b W_ib / sum_b V_b W_ib (Shepard's normalised SPH
    interpolation, so that a point near a wall reads the fluid's velocity, not a part of it); NaN where no
    particle lies within 2h. ``kernel_f`` is the kernel's shape f(q) (the normalisation cancels)."""
    d = points[:, None, :] - x[None, :, :]
    w = kernel_f(np.sqrt(np.einsum("pnk,pnk->pn", d, d)) / h) * volume[None, :]
    s = w.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (w @ v) / s[:, None]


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


def air_in_water(x: np.ndarray, volume: np.ndarray, phase: np.ndarray, kind: np.ndarray, h: float,
                 kernel: str = "cubic_spline", water: int = 0, air: int = 1, bulk: float = 0.85) -> float:
    """How far the air's particles sit inside the water: over the water's bulk (the water particles whose
    support the water, themselves included, fills at least ``bulk`` of: sum_b V_b W_ab), the mean of the
    air's sum_b V_b W_ab over the water's. About 0.001 below a flat interface between two lattices (the
    row next to it, which the water fills 0.76 of at h = 1.3 dx, is not bulk); 1 where a lattice of air
    lies between the water's at the same spacing; NaN without bulk water. Walls are not counted, so water
    within about 2h of a wall, like that next to a free surface, is not bulk and is left out."""
    from scipy.spatial import cKDTree

    from .physics.kernels import get_kernel

    k = get_kernel(kernel)
    fluid = kind == 0
    wet = np.flatnonzero(fluid & (phase == water))
    near = np.flatnonzero(fluid & ((phase == water) | (phase == air)))
    if len(wet) == 0:
        return math.nan
    pairs = cKDTree(x[wet]).sparse_distance_matrix(cKDTree(x[near]), 2.0 * h, output_type="coo_matrix")
    a, b, r = pairs.row, near[pairs.col], pairs.data
    a, b, r = a[wet[a] != b], b[wet[a] != b], r[wet[a] != b]  # each particle itself is added below
    alpha = k.alpha(x.shape[1]) / h ** x.shape[1]
    w = volume[b] * alpha * k.f_np(np.minimum(r / h, 2.0))
    own = np.bincount(a, weights=w * (phase[b] == water), minlength=len(wet)).astype(float)  # int if no pairs
    own += volume[wet] * alpha * k.f_np(0.0)
    other = np.bincount(a, weights=w * (phase[b] == air), minlength=len(wet))
    sel = own >= bulk
    return float(np.mean(other[sel] / own[sel])) if sel.any() else math.nan


# ---------------------------------------------------------------------------- documents
def section_markers(name: str) -> tuple[str, str]:
    return f"<!-- {name}:begin -->", f"<!-- {name}:end -->"


def replace_section(document: str, name: str, text: str) -> str:
    """``document`` with the text between the markers of section ``name`` replaced by ``text``;
    the markers and the section are appended when the document has none."""
    begin, end = section_markers(name)
    body = f"{begin}\n{text.strip()}\n{end}"
    i, j = document.find(begin), document.find(end)
    if i >= 0 and j > i:
        return document[:i] + body + document[j + len(end):]
    if i >= 0 or j >= 0:
        raise ValueError(f"section {name!r}: unmatched markers")
    sep = "" if not document or document.endswith("\n\n") else ("\n" if document.endswith("\n") else "\n\n")
    return document + sep + body + "\n"


def write_doc_section(path, name: str, text: str, intro: str = "") -> Path:
    """Replace section ``name`` of the markdown file ``path`` (created with ``intro`` when it
    does not exist) and leave the rest of the file as it is."""
    path = Path(path)
    document = path.read_text() if path.is_file() else intro
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(replace_section(document, name, text))
    return path

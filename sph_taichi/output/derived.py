"""Fields computed from a saved frame for display: speed and vorticity (numpy only, no Taichi).

Vorticity is the curl of the SPH velocity gradient with the first-order correction of Bonet
and Lok (1999):

    grad v_a = [sum_b V_b (v_b - v_a) (x) gradW_ab] L_a^-1,   L_a = sum_b V_b (x_b - x_a) (x) gradW_ab,

which is exact for a linear velocity field also where the kernel support is cut by the free
surface. The kernel is the cubic spline of Eq. 12 (its normalisation cancels in the
product; it matters only for the uncorrected fallback). Only fluid particles are neighbours:
wall particles carry the wall's velocity, not the flow's.
"""
from __future__ import annotations

import numpy as np


def speed(velocity: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.asarray(velocity, dtype=np.float64), axis=1)


def _dW_dr(r: np.ndarray, h: float, dim: int) -> np.ndarray:
    """dW/dr of the cubic spline, W = alpha_d / h^dim f(r/h) (support 2h)."""
    alpha = {2: 15.0 / (7.0 * np.pi), 3: 3.0 / (2.0 * np.pi)}[dim]
    q = r / h
    a = np.clip(2.0 - q, 0.0, None)
    b = np.clip(1.0 - q, 0.0, None)
    return alpha / h ** (dim + 1) * 0.5 * (4.0 * b * b - a * a)


def neighbour_pairs(x: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """All ordered pairs (a, b), a != b, closer than ``radius``: link cells of size ``radius``,
    particles sorted by cell, each particle paired with the particles of the 3^dim cells around it."""
    n, dim = x.shape
    cell = np.floor((x - x.min(axis=0)) / radius).astype(np.int64)
    ncell = cell.max(axis=0) + 1
    stride = np.cumprod(np.concatenate([[1], ncell[:-1]]))
    order = np.argsort(cell @ stride, kind="stable")
    keys = (cell @ stride)[order]
    pa, pb = [], []
    for offset in np.stack(np.meshgrid(*[[-1, 0, 1]] * dim, indexing="ij"), -1).reshape(-1, dim):
        other = cell + offset
        inside = np.all((other >= 0) & (other < ncell), axis=1)
        key = other @ stride
        start = np.searchsorted(keys, key, "left")
        count = np.where(inside, np.searchsorted(keys, key, "right") - start, 0)
        a = np.repeat(np.arange(n), count)
        first = np.repeat(np.cumsum(count) - count, count)
        b = order[np.repeat(start, count) + np.arange(count.sum()) - first]
        pa.append(a)
        pb.append(b)
    a, b = np.concatenate(pa), np.concatenate(pb)
    r2 = np.sum((x[a] - x[b]) ** 2, axis=1)
    keep = (a != b) & (r2 < radius * radius)
    return a[keep], b[keep]


def vorticity(x: np.ndarray, v: np.ndarray, volume: np.ndarray, h: float) -> np.ndarray:
    """Vorticity of every particle given: omega_z in 2D (shape (n,)), the vector in 3D (n, 3).

    ``x``, ``v``: (n, dim) positions and velocities of the fluid particles; ``volume``: m/rho.
    A particle with less than about a quarter of a kernel support filled (det L_a < 0.05; a flat
    free surface gives 0.25, a right-angled corner 0.06), a droplet, gets the uncorrected
    gradient: there the corrected one amplifies noise.
    """
    x = np.asarray(x, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    n, dim = x.shape
    if n == 0:
        return np.zeros(0) if dim == 2 else np.zeros((0, 3))
    a, b = neighbour_pairs(x, 2.0 * h)
    x_ab = x[a] - x[b]
    r = np.sqrt(np.sum(x_ab**2, axis=1))
    with np.errstate(invalid="ignore", divide="ignore"):
        gradW = np.where(r[:, None] > 0, (_dW_dr(r, h, dim) / r)[:, None] * x_ab, 0.0)
    Vb = np.asarray(volume, dtype=np.float64)[b][:, None, None]
    G = np.zeros((n, dim, dim))  # sum V_b (v_b - v_a) (x) gradW_ab
    L = np.zeros((n, dim, dim))  # sum V_b (x_b - x_a) (x) gradW_ab
    np.add.at(G, a, Vb * (v[b] - v[a])[:, :, None] * gradW[:, None, :])
    np.add.at(L, a, Vb * (-x_ab)[:, :, None] * gradW[:, None, :])
    good = np.linalg.det(L) > 0.05
    Linv = np.broadcast_to(np.eye(dim), (n, dim, dim)).copy()
    Linv[good] = np.linalg.inv(L[good])
    grad = G @ Linv  # grad[a, i, j] = d v_i / d x_j
    if dim == 2:
        return grad[:, 1, 0] - grad[:, 0, 1]
    return np.stack([grad[:, 2, 1] - grad[:, 1, 2], grad[:, 0, 2] - grad[:, 2, 0],
                     grad[:, 1, 0] - grad[:, 0, 1]], axis=1)

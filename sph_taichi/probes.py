"""Probes: SPH interpolation at fixed points (Eq. 14), sampled inside the run, and running
time averages: mean velocity and density, air concentration and turbulence intensities.

    u(r_i) = sum_b m_b u_b / rho_b W_ib,    rho(r_i) = sum_b m_b W_ib,

over every non-wall particle regardless of phase; sigma = sum_b (m_b/rho_b) W_ib, the
filled part of the kernel support, is recorded so that a point outside the fluid reads as
such, and so is sigma_wall = sum_walls dx^d W_ib, the part of the support that lies in the
wall layers. Beside Eq. 14's velocity, which reads low where walls or empty space fill part of
the support, the mean files give the fluid's own velocity there, u / sigma (Shepard's normalised
interpolation), averaged over the samples with fluid in the support. The air concentration
follows from the mean density, C = (rho_w - <rho>')/(rho_w - rho_a), with <rho>' = <rho>/(1 -
sigma_wall): near a step the walls fill part of the support, and without that division water
next to a tread would read as partly air (away from walls sigma_wall = 0 and <rho>' is Eq. 14's density). Empty space
(above the air band) counts as air. In pure water C is not exactly 0: the water's compression (rho/rho0 - 1 up to
g d / c0^2 at depth d) and the unnormalised sum's error in disordered particles read as a small C of either sign,
which the mean files keep as computed (the profile picture clips C to [0, 1]). The turbulence intensities come
from the fluctuations of u about its mean at each point.
"""

import csv
import sys
from pathlib import Path

import numpy as np
import taichi as ti

from .state import REMOVED, WALL


def probe_points(spec, dim: int) -> np.ndarray:
    if spec.points is not None:
        return np.asarray(spec.points, float).reshape(-1, dim)
    if spec.line is not None:
        a, b = (np.asarray(p, float) for p in spec.line)
        s = np.linspace(0.0, 1.0, spec.n[0])
        return a + s[:, None] * (b - a)
    lo, hi = (np.asarray(p, float) for p in spec.grid)
    n = list(spec.n) * dim if len(spec.n) == 1 else list(spec.n)
    axes = [np.linspace(lo[a], hi[a], n[a]) for a in range(dim)]
    return np.stack([m.ravel() for m in np.meshgrid(*axes, indexing="ij")], axis=1)


@ti.data_oriented
class ProbeKernel:
    """The interpolation kernel bound to one solver's fields and link cells. It walks the cells of the step's
    binning, so a particle added after it (an inflow row's new particle, the air refill's) counts from the next
    step's samples on."""

    def __init__(self, solver, points: np.ndarray):
        self.solver = solver
        self.n = len(points)
        dim, real = solver.dim, solver.real
        self.points = ti.Vector.field(dim, real, shape=self.n)
        self.points.from_numpy(points.astype(solver.state_dtype()))
        self.out = ti.Vector.field(dim + 3, real, shape=self.n)  # u (dim), rho, sigma, sigma_wall

    @ti.func
    def _task(self, i, j, r, acc: ti.template()):
        s = self.solver.state
        r2 = r.dot(r)
        if r2 < acc.support2 and s.kind[j] == WALL:
            acc.sigma_wall += acc.volume * acc.alpha * self.solver.kernel.f(ti.sqrt(r2) * acc.inv_h)
        elif r2 < acc.support2 and s.kind[j] != REMOVED:  # marked by this step's kick: gone at the next binning
            w = acc.alpha * self.solver.kernel.f(ti.sqrt(r2) * acc.inv_h)
            m = self.solver.ph[self.solver.phase_of(j)].mass
            vol = m / s.rho[j]
            acc.u += vol * w * s.v[j]
            acc.rho += m * w
            acc.sigma += vol * w

    @ti.kernel
    def sample(self):
        P = self.solver.prm[None]
        for i in range(self.n):
            acc = ti.Struct(u=ti.Vector.zero(self.solver.real, self.solver.dim), rho=0.0, sigma=0.0,
                            sigma_wall=0.0, volume=P.volume, support2=P.support2, alpha=P.alpha, inv_h=P.inv_h)
            self.solver.cells.for_each_neighbor(i, self.points[i], self.solver.state.x, self._task, acc)
            for d in ti.static(range(self.solver.dim)):
                self.out[i][d] = acc.u[d]
            self.out[i][self.solver.dim] = acc.rho
            self.out[i][self.solver.dim + 1] = acc.sigma
            self.out[i][self.solver.dim + 2] = acc.sigma_wall


class Probe:
    def __init__(self, spec, dim: int, rho_water: float, rho_air: float | None):
        self.spec = spec
        self.dim = dim
        self.points = probe_points(spec, dim)
        n = len(self.points)
        self.rho_w, self.rho_a = rho_water, rho_air
        self.times: list[float] = []
        self.samples: list[np.ndarray] = []
        self.flushed = 0  # of them, those in the checkpoint's log (checkpoint.flush_probe_samples)
        self.count = 0
        self.sum = np.zeros((n, dim + 2))         # u, rho, sigma_wall
        self.sum2 = np.zeros((n, dim, dim))       # u_i u_j
        self.sum_fluid = np.zeros((n, dim))       # u / sigma, over the samples with sigma > 0
        self.count_fluid = np.zeros(n)
        self.kernel = None

    def window(self, t: float) -> bool:
        w = self.spec.average
        return w is None or (w[0] <= t <= w[1])

    def add(self, t: float, values: np.ndarray) -> None:
        self.times.append(t)
        self.samples.append(values)
        if self.window(t):
            u = values[:, : self.dim]
            self.sum[:, : self.dim] += u
            self.sum[:, self.dim] += values[:, self.dim]
            self.sum[:, self.dim + 1] += values[:, self.dim + 2]
            self.sum2 += u[:, :, None] * u[:, None, :]
            self.count += 1
            sigma = values[:, self.dim + 1]
            filled = sigma > 0.0
            self.sum_fluid[filled] += u[filled] / sigma[filled, None]
            self.count_fluid[filled] += 1

    def means(self) -> dict[str, np.ndarray]:
        """Eq. 14's means over the samples in the window; NaN everywhere when the window held none (a run that
        ended before it), never zeros that read as a result."""
        n = self.count if self.count else np.nan
        u = self.sum[:, : self.dim] / n
        rho = self.sum[:, self.dim] / n
        sigma_wall = self.sum[:, self.dim + 1] / n
        cov = self.sum2 / n - u[:, :, None] * u[:, None, :]
        rms = np.sqrt(np.maximum(np.einsum("pii->pi", cov), 0.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            u_fluid = np.where(self.count_fluid[:, None] > 0, self.sum_fluid / self.count_fluid[:, None], np.nan)
        out = {"u": u, "rho": rho, "rms": rms, "uv": cov[:, 0, 1] if self.dim > 1 else np.zeros(len(u)),
               "sigma_wall": sigma_wall, "u_fluid": u_fluid}
        if self.rho_a is not None:
            fill = 1.0 - sigma_wall
            with np.errstate(divide="ignore", invalid="ignore"):
                # a point with (almost) all of its support in the walls has no concentration
                rho_fluid = np.where(fill > 0.2, rho / np.maximum(fill, 0.2), np.nan)
            out["C"] = (self.rho_w - rho_fluid) / (self.rho_w - self.rho_a)
        return out


class ProbeSet:
    """All probes of a scene; ``after_step`` samples the ones that are due."""

    def __init__(self, specs, sim):
        params = sim.params
        rho0 = [p.rho0 for p in params.phases]
        rho_w = max(rho0)
        rho_a = min(rho0) if len(rho0) > 1 else None
        self.dim = params.dim
        self.probes = [Probe(s, params.dim, rho_w, rho_a) for s in specs]
        self.solver = None

    def _bind(self, solver):
        for p in self.probes:
            p.kernel = ProbeKernel(solver, p.points)
        self.solver = solver

    def sample(self, sim, probes=None) -> None:
        if self.solver is not sim.solver:  # a new stage has a new solver
            self._bind(sim.solver)
        for p in probes if probes is not None else self.probes:
            p.kernel.sample()
            values = p.kernel.out.to_numpy().astype(np.float64)
            p.add(sim.t, values)

    def after_step(self, sim) -> None:
        due = [p for p in self.probes if sim.steps % p.spec.every == 0]
        if due:
            self.sample(sim, due)

    # ------------------------------------------------------------------ output
    def write(self, out: Path) -> None:
        folder = Path(out) / "probes"
        folder.mkdir(parents=True, exist_ok=True)
        axes = "xyz"[: self.dim]
        for p in self.probes:
            with open(folder / f"{p.spec.name}.csv", "w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(["t", "point"] + [f"{a}" for a in axes] + [f"u_{a}" for a in axes]
                           + ["rho", "sigma", "sigma_wall"])
                for t, vals in zip(p.times, p.samples):
                    for k in range(len(p.points)):
                        w.writerow([f"{t:.8g}", k] + [f"{c:.8g}" for c in p.points[k]]
                                   + [f"{c:.8g}" for c in vals[k]])
            m = p.means()
            with open(folder / f"{p.spec.name}_mean.csv", "w", newline="") as fh:
                w = csv.writer(fh)
                head = ["point"] + list(axes) + [f"mean_u_{a}" for a in axes] + ["mean_rho"] \
                    + [f"rms_u_{a}" for a in axes] + ["uv", "sigma_wall"] \
                    + (["air_concentration"] if "C" in m else []) \
                    + [f"fluid_u_{a}" for a in axes] + ["samples"]
                w.writerow(head)
                for k in range(len(p.points)):
                    row = ([k] + list(p.points[k]) + list(m["u"][k]) + [m["rho"][k]] + list(m["rms"][k])
                           + [m["uv"][k], m["sigma_wall"][k]])
                    if "C" in m:
                        row.append(m["C"][k])
                    row += list(m["u_fluid"][k])
                    w.writerow([row[0]] + [f"{c:.8g}" for c in row[1:]] + [p.count])
            plots = []
            if p.spec.line is not None and p.count > 0:
                plots.append((self._plot_profile, folder / f"{p.spec.name}_profile.png"))
            if p.samples:
                plots.append((self._plot_series, folder / f"{p.spec.name}_series.png"))
            for draw, path in plots:
                try:
                    draw(p, path)
                except Exception as exc:  # the CSV files hold the results: a picture that fails is a warning
                    print(f"warning: {path} not drawn ({type(exc).__name__}: {exc})", file=sys.stderr)

    SERIES_POINTS = 6  # the most points a probe's time-series plot draws (evenly spread over its points)

    def _plot_series(self, p: Probe, path: Path) -> None:
        """The samples against time at up to SERIES_POINTS of the probe's points: Eq. 14's velocity components
        and density, with the averaging window shaded."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        t = np.asarray(p.times, float)
        n = len(p.points)
        chosen = np.unique(np.linspace(0, n - 1, min(n, self.SERIES_POINTS)).round().astype(int))
        values = np.stack([v[chosen] for v in p.samples])  # (samples, chosen points, u..., rho, sigma, sigma_wall)
        axes = "xyz"[: p.dim]
        panels = [(f"u_{a}, Eq. 14 (m/s)", values[:, :, k]) for k, a in enumerate(axes)]
        panels.append(("rho, Eq. 14 (kg/m^3)", values[:, :, p.dim]))
        fig, axs = plt.subplots(len(panels), 1, figsize=(9, 2.2 * len(panels)), sharex=True)
        window = p.spec.average
        for ax, (label, v) in zip(axs, panels):
            for col, k in enumerate(chosen):
                where = ", ".join(f"{c:.4g}" for c in p.points[k])
                ax.plot(t, v[:, col], lw=0.8, marker="." if len(t) < 30 else None, label=f"point {k} ({where})")
            if window:
                ax.axvspan(window[0], window[1], color="gray", alpha=0.15, lw=0)
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
        axs[0].legend(fontsize=7, ncol=2, loc="upper left")
        axs[-1].set_xlabel("t (s)")
        shown = f"{len(chosen)} of its {n} points" if len(chosen) < n else f"its {n} point" + ("s" if n > 1 else "")
        fig.suptitle(f"probe {p.spec.name}: {len(t)} samples, every {p.spec.every} steps, at {shown}"
                     + (f"; averaging window t in [{window[0]:g}, {window[1]:g}] s shaded" if window else ""),
                     fontsize=9)
        fig.tight_layout()
        fig.savefig(path, dpi=90)
        plt.close(fig)

    def _plot_profile(self, p: Probe, path: Path) -> None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        m = p.means()
        a, b = (np.asarray(q, float) for q in p.spec.line)
        s = np.linalg.norm(p.points - a, axis=1)
        panels = [("mean velocity (m/s)", [(m["u"][:, 0], "u"), (m["u"][:, 1], "v"),
                                           (m["u_fluid"][:, 0], "u, fluid's own"),
                                           (m["u_fluid"][:, 1], "v, fluid's own")])]
        if "C" in m:
            panels.append(("air concentration C", [(np.clip(m["C"], 0.0, 1.0), "C")]))
        panels.append(("turbulence intensity (m/s)", [(m["rms"][:, 0], "u'"), (m["rms"][:, 1], "v'")]))
        fig, axs = plt.subplots(1, len(panels), figsize=(3.2 * len(panels), 4), sharey=True)
        for ax, (title, curves) in zip(np.atleast_1d(axs), panels):
            for values, label in curves:
                ax.plot(values, s, marker=".", ls="--" if "own" in label else "-", label=label)
            ax.set_xlabel(title)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
        start = ", ".join(f"{c:.4g}" for c in a)
        np.atleast_1d(axs)[0].set_ylabel(f"distance along the line from ({start}) (m)")
        window = p.spec.average
        fig.suptitle(f"probe {p.spec.name}: {p.count} samples"
                     + (f", t in [{window[0]:g}, {window[1]:g}] s" if window else ""), fontsize=9)
        fig.tight_layout()
        fig.savefig(path, dpi=90)
        plt.close(fig)

"""The time loop: steps, output times, diagnostics, observers, the guard and the summary."""
from __future__ import annotations

import math
import time
from typing import Callable

import numpy as np

from .config.schema import Scene
from .output.run_folder import RunFolder
from .output.vtk import frame_arrays
from .params import Params, derive
from .scene.build import ParticleSet, build_particles
from .solver import Solver, Unstable
from .state import FLUID, WALL

Observer = Callable[["Simulation", dict], None]


class Simulation:
    def __init__(self, scene: Scene, params: Params | None = None, particles: ParticleSet | None = None):
        from .runtime import ensure_taichi

        self.scene = scene
        self.params = params or derive(scene)
        ensure_taichi(scene.runtime.arch, self.params.precision, scene.runtime.threads, scene.runtime.offline_cache)
        self.particles = particles if particles is not None else build_particles(scene, self.params)
        t0 = time.perf_counter()
        self.solver = Solver(self.params, self.particles)
        self.solver.initialise()
        self.setup_s = time.perf_counter() - t0
        self.masses = np.array([p.mass for p in self.params.phases])
        self.limit_counts = {"acoustic": 0, "force": 0, "viscous": 0, "skin": 0}
        self.dt = 0.0
        self.limit = ""
        self.initial = self.diagnostics(self.snapshot(), 0.0)

    # ------------------------------------------------------------------ state
    @property
    def t(self) -> float:
        return self.solver.t

    @property
    def steps(self) -> int:
        return self.solver.steps

    def snapshot(self) -> dict:
        return self.solver.state.snapshot()

    def diagnostics(self, snap: dict, wall_s: float) -> dict:
        fluid = snap["kind"] != WALL
        row = {"step": self.steps, "t": self.t, "dt": self.dt, "dt_limit": self.limit,
               "n_active": int(len(snap["x"])), "wall_s": wall_s}
        removed = self.solver.removed.to_numpy()
        for k, ph in enumerate(self.params.phases):
            # each particle of a phase carries rho0 dx^d: the phase mass is count x mass
            row[f"mass_{ph.name}"] = int(np.sum(fluid & (snap["phase"] == k))) * ph.mass
            if k in self.params.remove_escaped:
                row[f"removed_{ph.name}"] = int(removed[k])
        v = snap["v"][fluid].astype(np.float64)
        m = self.masses[snap["phase"][fluid].astype(np.int64)]
        speed2 = np.einsum("ij,ij->i", v, v)
        row["kinetic_energy"] = float(0.5 * np.sum(m * speed2))
        row["max_speed"] = float(np.sqrt(speed2.max())) if len(speed2) else 0.0
        rho0 = np.array([p.rho0 for p in self.params.phases])[snap["phase"][fluid].astype(np.int64)]
        row["max_density_error"] = float(np.abs(snap["rho"][fluid] / rho0 - 1.0).max()) if fluid.any() else 0.0
        return row

    def frame(self, snap: dict):
        return frame_arrays(snap, self.masses, self.scene.output.fields, self.params.dim)

    # ------------------------------------------------------------------ loop
    def run(self, folder: RunFolder | None = None, progress: bool = True, observers: tuple[Observer, ...] = (),
            t_end: float | None = None, max_steps: int | None = None) -> dict:
        P = self.params
        t_end = P.t_end if t_end is None else t_end
        max_steps = max_steps or self.scene.numerics.max_steps
        interval = P.output_interval
        columns = list(self.initial.keys())
        if folder is not None:
            folder.open_diagnostics(columns)
        bar = _progress(t_end, progress)
        wall0 = time.perf_counter()
        out_index = 0
        blocked_s = 0.0
        status, message, info = "ok", "", None

        def output():
            nonlocal out_index, blocked_s
            tb = time.perf_counter()
            snap = self.snapshot()
            row = self.diagnostics(snap, time.perf_counter() - wall0)
            if folder is not None:
                folder.diagnostics.write(row)
                if folder.frames is not None:
                    points, data = self.frame(snap)
                    folder.frames.put(out_index, self.t, points, data)
            for obs in observers:
                obs(self, snap)
            out_index += 1
            blocked_s += time.perf_counter() - tb
            return row

        last_row = output()
        next_out = interval
        last_bar = wall0
        try:
            while self.t < t_end * (1 - 1e-12) and (max_steps is None or self.steps < max_steps):
                dt, limit = self.solver.next_dt()
                target = min(t_end, next_out)
                if self.t + dt >= target * (1 - 1e-12):
                    dt = max(target - self.t, 0.0)
                    hit = True
                else:
                    hit = False
                self.dt, self.limit = dt, limit
                self.limit_counts[limit] += 1
                self.solver.step(dt)
                if hit:
                    if abs(self.t - t_end) <= 1e-12 * t_end:
                        self.solver.t = t_end
                    last_row = output()
                    while next_out <= self.t * (1 + 1e-12):
                        next_out += interval
                now = time.perf_counter()
                if bar is not None and now - last_bar > 0.25:
                    bar.n = min(self.t, t_end)
                    bar.set_postfix_str(f"step {self.steps}, dt {dt:.2e} ({limit}), "
                                        f"{self.steps / (now - wall0):.0f} steps/s", refresh=False)
                    bar.refresh()
                    last_bar = now
            if abs(last_row["t"] - self.t) > 0 or last_row["step"] != self.steps:
                last_row = output()
        except Unstable as exc:
            status, message, info = "unstable", str(exc), exc.info
            if folder is not None:
                folder.diagnostics.write(self.diagnostics(self.snapshot(), time.perf_counter() - wall0))
                points, data = self.frame(self.snapshot())
                try:
                    folder.write_unstable(points, data)
                except RuntimeError:
                    pass
        except KeyboardInterrupt:
            status, message = "interrupted", f"interrupted at t = {self.t:.6g} s (step {self.steps})"
        finally:
            if bar is not None:
                bar.n = min(self.t, t_end)
                bar.refresh()
                bar.close()
        loop_s = time.perf_counter() - wall0
        if folder is not None:
            folder.close()  # waits for the frame writer
        return self.summary(status, message, info, loop_s, blocked_s, folder)

    def summary(self, status, message, info, loop_s, blocked_s, folder) -> dict:
        final = self.diagnostics(self.snapshot(), loop_s)
        n = final["n_active"]
        mass_check = {}
        for ph in self.params.phases:
            key = f"mass_{ph.name}"
            mass_check[ph.name] = {"initial": self.initial[key], "final": final[key],
                                   "exact": self.initial[key] == final[key]}
        out = {
            "status": status,
            "message": message,
            "t": self.t,
            "steps": self.steps,
            "n_particles": n,
            "setup_s": self.setup_s,
            "loop_s": loop_s,
            "particle_steps_per_s": n * self.steps / loop_s if loop_s > 0 and self.steps else 0.0,
            "wall_s_per_simulated_s": loop_s / self.t if self.t > 0 else math.nan,
            "dt_limit_counts": dict(self.limit_counts),
            "final": {"max_speed": final["max_speed"], "kinetic_energy": final["kinetic_energy"],
                      "max_density_error": final["max_density_error"], "mass": mass_check},
            "output": {"blocked_s": blocked_s,
                       "frames": len(folder.frames.entries) if folder and folder.frames else 0,
                       "frame_write_s": folder.frames.write_s if folder and folder.frames else 0.0},
        }
        if info is not None:
            out["unstable"] = info
        return out


def _progress(total: float, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="s", unit_scale=False, dynamic_ncols=True,
                bar_format="{l_bar}{bar}| t={n:.4f}/{total:.4g} s [{elapsed}<{remaining}] {postfix}")

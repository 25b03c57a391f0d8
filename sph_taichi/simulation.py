"""The time loop: steps, stages, output times, diagnostics, probes, observers, the guard and
the summary."""
from __future__ import annotations

import math
import signal
import sys
import threading
import time
from typing import Callable

import numpy as np

from .config.schema import Scene
from .output.logs import duration
from .output.run_folder import RunFolder
from .output.vtk import frame_arrays
from .params import Params, derive, stages_of
from .scene.build import ParticleSet, attach_geometry, build_particles, solids_of
from .runtime import release_free_memory
from .solver import REMOVAL_REASONS, CapacityExceeded, Solver, Unstable
from .state import FLUID, WALL

Observer = Callable[["Simulation", dict], None]


class Simulation:
    def __init__(self, scene: Scene, params: Params | None = None, particles: ParticleSet | None = None,
                 stage_index: int = 0):
        """A run of ``scene`` from its start, or from ``particles`` at stage ``stage_index`` (a resume: see
        from_checkpoint)."""
        from .runtime import ensure_taichi

        self.scene = scene
        self.stages = stages_of(scene)
        self.stage_index = stage_index
        self.params = params or derive(scene, self.stages[stage_index][1])
        for _, mode in self.stages[1:]:  # a later stage whose numbers are refused is refused now, not at its switch
            derive(scene, mode)
        ensure_taichi(scene.runtime.arch, self.params.precision, scene.runtime.threads, scene.runtime.offline_cache,
                      fast_math=scene.runtime.fast_math,
                      advanced_optimization=scene.runtime.advanced_optimization)
        particles = particles if particles is not None else build_particles(scene, self.params)
        self.n_initial = len(particles)
        # the particle set a later stage's solver was built from (its field shapes follow from it): a checkpoint
        # of that stage keeps it
        self.stage_particles: dict[str, np.ndarray] = {}
        if stage_index > 0:
            self.stage_particles = _core_arrays(particles)
        self.masses = np.array([p.mass for p in self.params.phases])
        n_ph = len(self.params.phases)
        # counters of earlier stages (the solver's own restart at each stage)
        self._carried = {"removed_why": np.zeros((n_ph, len(REMOVAL_REASONS)), int), "added": 0,
                         "contacts": np.zeros(n_ph, int),
                         "inflow": np.zeros(n_ph, int), "outflow": np.zeros(n_ph, int)}
        self.open_regions = any(m == "open" for _, m in self.stages) and (
            scene.boundaries.inflow is not None or scene.boundaries.outflow is not None)
        t0 = time.perf_counter()
        self.solver = Solver(self.params, particles)
        del particles  # the fields hold the particles now; the float64 set-up copy goes
        self.solver.initialise()
        self.setup_s = time.perf_counter() - t0
        self.limit_counts = {"acoustic": 0, "force": 0, "viscous": 0, "skin": 0}
        self.dt = 0.0  # the last step taken
        self.dt_set, self.limit = 0.0, ""  # the step the limits set then, and which one (a step cut short to land
        # on an output time, a stage's start or t_end takes less; limit_counts counts it as "output" or "stage")
        self.events: list[dict] = []
        self.probes = None
        if scene.probes:
            from .probes import ProbeSet

            self.probes = ProbeSet(scene.probes, self)
        self.initial = self.diagnostics(self.snapshot(), 0.0)
        release_free_memory()

    # ------------------------------------------------------------------ state
    @property
    def t(self) -> float:
        return self.solver.t

    @property
    def steps(self) -> int:
        return self.solver.steps

    @property
    def stage(self) -> str:
        return self.stages[self.stage_index][1]

    def snapshot(self) -> dict:
        return self.solver.state.snapshot()

    @property
    def removing(self) -> tuple[int, ...]:
        """Phases whose particles may be deleted: escaped light particles, pruned far air."""
        ks = set(self.params.remove_escaped)
        if self.params.air_prune is not None:
            ks.add(self.params.air_prune["phase"])
        return tuple(sorted(ks))

    def counters(self) -> dict[str, np.ndarray]:
        s = self.solver
        why = self._carried["removed_why"] + s.removed_why.to_numpy()
        return {"removed": why.sum(axis=1), "removed_why": why,
                "added": self._carried["added"] + s.added,
                "contacts": self._carried["contacts"] + s.contacts.to_numpy(),
                "inflow": self._carried["inflow"] + s.inflow_count.to_numpy(),
                "outflow": self._carried["outflow"] + s.outflow_count.to_numpy()}

    def diagnostics(self, snap: dict, wall_s: float) -> dict:
        """One row of diagnostics.csv. Masses count the fluid of the main region (kind fluid);
        inflow_/outflow_ are the net masses that crossed into and out of it (a particle a backflow carries back
        out of the outflow region counts against the outflow)."""
        fluid = snap["kind"] == FLUID
        row = {"step": self.steps, "t": self.t, "dt": self.dt_set, "dt_limit": self.limit, "stage": self.stage,
               "n_active": int(len(snap["x"])), "wall_s": wall_s}
        c = self.counters()
        for k, ph in enumerate(self.params.phases):
            # each particle of a phase carries rho0 dx^d: the phase mass is count x mass
            row[f"mass_{ph.name}"] = int(np.sum(fluid & (snap["phase"] == k))) * ph.mass
            if k in self.removing:
                row[f"removed_{ph.name}"] = int(c["removed"][k])
            if self.params.air_refill is not None and k == self.params.air_refill["phase"]:
                row[f"added_{ph.name}"] = int(c["added"])
            if self.params.wall_clearance > 0.0:
                row[f"contacts_{ph.name}"] = int(c["contacts"][k])
            if self.open_regions:
                row[f"inflow_{ph.name}"] = int(c["inflow"][k]) * ph.mass
                row[f"outflow_{ph.name}"] = int(c["outflow"][k]) * ph.mass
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

    # ------------------------------------------------------------------ stages
    def switch_stage(self) -> None:
        """Start the next stage: a new solver (its compile-time structure may differ: regions,
        periodicity) on the particles of the main region; inflow and outflow particles end."""
        t0 = time.perf_counter()
        old = self.solver
        c = self.counters()
        self._carried = c
        self.stage_index += 1
        mode = self.stage
        params = derive(self.scene, mode)
        snap = old.state.snapshot(("x", "v", "rho", "phase", "kind", "slip", "id"))
        keep = (snap["kind"] == FLUID) | (snap["kind"] == WALL)
        x = snap["x"].astype(np.float64)
        lo, hi = np.array(params.domain_lo), np.array(params.domain_hi)
        for a in params.periodic:
            # only the main region is periodic: fluid and walls outside the period end here
            keep &= (x[:, a] >= lo[a]) & (x[:, a] < hi[a])
        n_before = int(np.sum(snap["kind"] == FLUID))
        particles = ParticleSet(x=x[keep], v=snap["v"][keep], rho=snap["rho"][keep], phase=snap["phase"][keep],
                                kind=snap["kind"][keep], slip=snap["slip"][keep], id=snap["id"][keep])
        attach_geometry(particles, solids_of(self.scene, params), params)
        solver = Solver(params, particles)
        self.stage_particles = _core_arrays(particles)
        solver.t, solver.steps = old.t, old.steps
        solver.next_id[None] = int(old.next_id[None])
        solver.initialise()
        dropped = int(len(snap["x"]) - int(keep.sum()))
        self.solver, self.params = solver, params
        del old, snap
        release_free_memory()
        self.events.append({"t": self.t, "step": self.steps, "stage": mode,
                            "fluid_particles": int(np.sum(particles.kind == FLUID)),
                            "dropped_region_particles": dropped,
                            "fluid_before": n_before,
                            # wall seconds to build the solver, its kernels compiled where not in the cache (in
                            # the loop's time and rates)
                            "setup_s": time.perf_counter() - t0})

    @classmethod
    def from_checkpoint(cls, scene: Scene, meta: dict, arrays: dict, folder) -> "Simulation":
        """The run of a checkpoint (checkpoint.read) in run folder ``folder`` as it was at its output time, built
        for ``scene`` (the run's own config, with at most the keys of checkpoint.RESUMABLE changed)."""
        from . import checkpoint

        k = int(meta["stage_index"])
        params = derive(scene, stages_of(scene)[k][1])
        particles = None
        if k > 0:
            built = checkpoint.built_particles(arrays)
            if built is None:
                raise ValueError("the checkpoint of a later stage lacks the particle set its solver was built from")
            particles = ParticleSet(**{name: built[name] for name in _CORE})
            attach_geometry(particles, solids_of(scene, params), params)
        sim = cls(scene, params, particles, stage_index=k)
        checkpoint.restore(sim, meta, arrays, folder)
        return sim

    # ------------------------------------------------------------------ loop
    def run(self, folder: RunFolder | None = None, progress: bool = True, observers: tuple[Observer, ...] = (),
            t_end: float | None = None, max_steps: int | None = None, resume: dict | None = None,
            graceful_interrupt: bool = False) -> dict:
        """Step to t_end (or max_steps), with an output at t = 0 and at every output interval. ``resume``: the
        time loop's state of a checkpoint (its meta["loop"]); the run goes on from there and writes no output
        at its start. With a folder and output.checkpoint, checkpoint.npz follows every output. A Ctrl-C
        (SIGINT) stops the run with status "interrupted"; with ``graceful_interrupt`` (the CLI) a first one
        stops it after the current step with an output and a checkpoint, a second one at once."""
        P = self.params
        t_end = P.t_end if t_end is None else t_end
        max_steps = max_steps or self.scene.numerics.max_steps
        interval = P.output_interval
        columns = list(self.initial.keys())
        if folder is not None:
            folder.open_diagnostics(columns)
        bar = _progress(t_end, progress, self.t)
        steps_at_start = self.steps  # a resumed run's rate counts its own steps
        self.t_at_start = self.t  # and its wall seconds per simulated second its own time
        wall0 = time.perf_counter()
        out_index = int(resume["out_index"]) if resume else 0
        entries = [tuple(e) for e in resume["entries"]] if resume else []  # the frames so far, for a checkpoint
        self.resumes = (list(resume.get("resumes", [])) + [{"t": self.t, "step": self.steps}]) if resume else []
        checkpoints = folder is not None and self.scene.output.checkpoint
        blocked_s = 0.0
        status, message, info = "ok", "", None
        self.run_t_end = t_end
        self.particle_steps = 0
        n_now = self.solver.state.n_active
        steps_at_count = self.steps

        def output():
            nonlocal out_index, blocked_s, n_now, steps_at_count
            tb = time.perf_counter()
            snap = self.snapshot()
            row = self.diagnostics(snap, time.perf_counter() - wall0)
            self.particle_steps += n_now * (self.steps - steps_at_count)
            n_now, steps_at_count = row["n_active"], self.steps
            if folder is not None:
                folder.diagnostics.write(row)
                if folder.frames is not None:
                    points, data = self.frame(snap)
                    folder.frames.put(out_index, self.t, points, data)
                    entries.append((self.t, f"frames/frame_{out_index:05d}.vtp"))
            for obs in observers:
                obs(self, snap)
            del snap
            release_free_memory(collect=False)  # the frame's copies, so the run's resident size stays flat
            out_index += 1
            blocked_s += time.perf_counter() - tb
            return row

        def save_checkpoint():
            nonlocal blocked_s
            if checkpoints:
                from . import checkpoint

                tb = time.perf_counter()
                checkpoint.flush_probe_samples(self, folder.path)
                folder.write_checkpoint(checkpoint.collect(self, {
                    "out_index": out_index, "next_out": next_out, "interval": interval,
                    "entries": [list(e) for e in entries], "resumes": self.resumes}))
                blocked_s += time.perf_counter() - tb

        last_bar = wall0
        next_out = interval
        if resume:  # the checkpoint's schedule, or one from now at a changed interval
            next_out = float(resume["next_out"]) if resume["interval"] == interval else self.t + interval
        last_row = {"t": self.t, "step": self.steps}  # a resumed run's output here was the checkpoint's
        stop = _StopOnInterrupt(graceful_interrupt, "an output and a checkpoint" if checkpoints else "an output")
        at_once = False
        try:
            if resume is None:
                last_row = output()
                save_checkpoint()
            while self.t < t_end * (1 - 1e-12) and (max_steps is None or self.steps < max_steps):
                if stop.requested:
                    status, message = "interrupted", stop.message(self.t, self.steps)
                    break
                next_stage = self.stages[self.stage_index + 1][0] if self.stage_index + 1 < len(self.stages) \
                    else math.inf
                if self.t >= next_stage * (1 - 1e-12):
                    if bar is not None:  # the new solver compiles its kernels where they are not in the cache
                        bar.write(f"stage {self.stages[self.stage_index + 1][1]} from t = {self.t:.4g} s: a solver "
                                  f"of its own (its kernels compile the first time, then load from the cache)",
                                  file=sys.stderr)
                    self.switch_stage()
                    continue
                dt, limit = self.solver.next_dt()
                target = min(t_end, next_out, next_stage)
                hit_out = False
                self.dt_set, self.limit = dt, limit
                if self.t + dt >= target * (1 - 1e-12):
                    cut = max(target - self.t, 0.0)
                    if cut < dt * (1 - 1e-9):  # the schedule, not a limit, sets this step
                        limit = "stage" if target == next_stage and target not in (next_out, t_end) else "output"
                    dt = cut
                    hit_out = target == next_out or target == t_end
                self.dt = dt
                self.limit_counts[limit] = self.limit_counts.get(limit, 0) + 1
                self.solver.step(dt)
                if self.probes is not None:
                    self.probes.after_step(self)
                if hit_out:
                    if abs(self.t - t_end) <= 1e-12 * t_end:
                        self.solver.t = t_end
                    last_row = output()
                    while next_out <= self.t * (1 + 1e-12):
                        next_out += interval
                    save_checkpoint()
                now = time.perf_counter()
                if bar is not None and now - last_bar > 0.25:
                    bar.n = min(self.t, t_end)
                    bar.set_postfix_str(f"step {self.steps}, dt {dt:.2e} ({limit}), "
                                        f"{(self.steps - steps_at_start) / (now - wall0):.0f} steps/s",
                                        refresh=False)
                    bar.refresh()
                    last_bar = now
            if abs(last_row["t"] - self.t) > 0 or last_row["step"] != self.steps:
                last_row = output()
                save_checkpoint()
            if status == "ok" and max_steps is not None and self.t < t_end * (1 - 1e-12):  # stopped by max_steps
                message = (f"numerics.max_steps = {max_steps:,} reached at t = {self.t:.6g} s, before t_end = "
                           f"{t_end:g} s")
        except Unstable as exc:
            status, message, info = "unstable", str(exc), exc.info
            if folder is not None:
                folder.diagnostics.write(self.diagnostics(self.snapshot(), time.perf_counter() - wall0))
                points, data = self.frame(self.snapshot())
                try:
                    folder.write_unstable(points, data)
                except RuntimeError:
                    pass
        except CapacityExceeded as exc:
            status, message = "capacity", str(exc)
        except KeyboardInterrupt:  # a second Ctrl-C or SIGTERM (or a first one without graceful_interrupt)
            status, message = "interrupted", stop.message(self.t, self.steps)
            at_once = True
        except BaseException:  # anything else: the frame writer finishes what it has before the error goes on
            if folder is not None:
                folder.close_after_error()
            raise
        finally:
            stop.restore()
            if bar is not None:
                bar.n = min(self.t, t_end)
                bar.close()  # shows the last state
        loop_s = time.perf_counter() - wall0
        self.particle_steps += n_now * (self.steps - steps_at_count)
        if self.probes is not None and folder is not None:
            try:
                self.probes.write(folder.path)
            except BaseException:  # the frames and the checkpoint queued before are still written whole
                folder.close_after_error()
                raise
        if folder is not None:
            folder.close()  # waits for the frame writer
        summary = self.summary(status, message, info, loop_s, blocked_s, folder)
        if at_once:
            summary["stopped_at_once"] = True
        return summary

    def summary(self, status, message, info, loop_s, blocked_s, folder) -> dict:
        final = self.diagnostics(self.snapshot(), loop_s)
        t0 = getattr(self, "t_at_start", 0.0)  # where this run (a resume: since its checkpoint) started
        mass_check = {}
        for ph in self.params.phases:
            key = f"mass_{ph.name}"
            mass_check[ph.name] = {"initial": self.initial[key], "final": final[key],
                                   "exact": self.initial[key] == final[key]}
        out = {
            "status": status,
            "message": message,
            # "ok" is a run that ended as its config asked: at t_end, or at numerics.max_steps before it
            "stopped_by": ("t_end" if self.t >= getattr(self, "run_t_end", self.params.t_end) * (1 - 1e-12)
                           else "max_steps")
            if status == "ok" else status,
            "t": self.t,
            "steps": self.steps,
            "n_particles": final["n_active"],
            "setup_s": self.setup_s,
            "light_passes": "serial" if self.solver.serial_light else "parallel",
            "pair_walk": "once" if self.solver.pair_once else "gather",
            "continuity_walk": "once" if self.solver.continuity_once else "gather",
            "integrator": self.params.integrator,
            "loop_s": loop_s,
            "particle_steps_per_s": getattr(self, "particle_steps", 0) / loop_s if loop_s > 0 else 0.0,
            "wall_s_per_simulated_s": loop_s / (self.t - t0) if self.t > t0 else math.nan,
            "dt_limit_counts": dict(self.limit_counts),
            "final": {"max_speed": final["max_speed"], "kinetic_energy": final["kinetic_energy"],
                      "max_density_error": final["max_density_error"], "mass": mass_check},
            "output": {"blocked_s": blocked_s,
                       "frames": len(folder.frames.entries) if folder and folder.frames else 0,
                       "frame_write_s": folder.frames.write_s if folder and folder.frames else 0.0},
        }
        if self.events:
            out["stages"] = self.events
        if getattr(self, "resumes", None):  # loop_s and the rates above are those since the last resume
            out["resumed"] = self.resumes
        if self.open_regions:
            c = self.counters()
            out["flux"] = {ph.name: {"in": int(c["inflow"][k]) * ph.mass, "out": int(c["outflow"][k]) * ph.mass}
                           for k, ph in enumerate(self.params.phases)}
        if self.removing:
            why = self.counters()["removed_why"]
            out["removed"] = {self.params.phases[k].name: dict(zip(REMOVAL_REASONS, map(int, why[k])))
                              for k in self.removing}
        if self.params.wall_clearance > 0.0:
            c = self.counters()
            out["wall_contacts"] = {ph.name: int(c["contacts"][k]) for k, ph in enumerate(self.params.phases)}
        if info is not None:
            out["unstable"] = info
        return out


class _LineProgress:
    """The progress of a run whose stderr is not a terminal (a batch job's log, a pipe): a line each time the
    run passes another tenth of its time and at least once a minute, and one at the end, instead of a bar
    redrawn four times a second with carriage returns. The same calls as the tqdm bar the loop drives."""

    EVERY_S = 60.0

    def __init__(self, total: float, start: float, stream=None):
        self.total, self.n = total, start
        self._start_n, self._start = start, time.perf_counter()
        self._last = self._start
        self._next_tenth = math.floor(10.0 * start / total + 1e-9) + 1 if total > 0 else 11
        self._postfix, self._postfix_n = "", start
        self._said_n, self._estimated, self._broken = None, False, False
        self._stream = stream or sys.stderr

    def write(self, text: str, file=None) -> None:
        """A line of its own between the progress lines (tqdm's write, for the same calls)."""
        if not self._broken:
            try:
                print(text, file=file or self._stream, flush=True)
            except (OSError, ValueError):
                self._broken = True

    def set_postfix_str(self, text: str, refresh: bool = False) -> None:
        self._postfix, self._postfix_n = text, self.n  # what it says holds at this time only

    def refresh(self) -> None:
        now = time.perf_counter()
        tenth = self.total > 0 and self.n >= self._tenth_at()
        if tenth or now - self._last >= self.EVERY_S:
            self._say(now)
            while self.total > 0 and self._tenth_at() <= self.n:
                self._next_tenth += 1

    def _tenth_at(self) -> float:
        """The time at which the next tenth of the run is passed (a hair early, so that rounding in the sum of
        the steps does not skip the line at t_end)."""
        return self._next_tenth * self.total / 10.0 * (1 - 1e-12)

    def close(self) -> None:
        """The last line: where the run stopped, with no time to go (it may have stopped before the end)."""
        if self.n != self._start_n and (self.n != self._said_n or self._estimated):
            self._say(time.perf_counter(), final=True)

    def _say(self, now: float, final: bool = False) -> None:
        if self._broken:
            return
        self._last, self._said_n = now, self.n
        share = f" ({100 * self.n / self.total:.0f} %)" if self.total > 0 else ""
        rate = (self.n - self._start_n) / (now - self._start) if now > self._start else 0.0
        left = ""
        if rate > 0 and self.n < self.total and not final:
            go = (self.total - self.n) / rate
            left = ", under 1 s to go" if go < 1 else f", about {duration(go)} to go"
        what = f", {self._postfix}" if self._postfix and self._postfix_n == self.n else ""
        self._estimated = bool(left)
        try:
            print(f"progress: t = {self.n:.6g} of {self.total:g} s{share}{what}, {duration(now - self._start)} "
                  f"elapsed{left}", file=self._stream, flush=True)
        except OSError:  # a full disk or a closed pipe: the run goes on without its progress lines
            self._broken = True


def _progress(total: float, enabled: bool, start: float = 0.0):
    if not enabled:
        return None
    if not sys.stderr.isatty():
        return _LineProgress(total, start)
    from tqdm import tqdm

    return tqdm(total=total, initial=start, unit="s", unit_scale=False, dynamic_ncols=True,
                bar_format="{l_bar}{bar}| t={n:.4f}/{total:.4g} s [{elapsed}<{remaining}] {postfix}")


_CORE = ("x", "v", "rho", "phase", "kind", "slip", "id")


def _core_arrays(particles: ParticleSet) -> dict[str, np.ndarray]:
    return {name: np.asarray(getattr(particles, name)).copy() for name in _CORE}


class _StopOnInterrupt:
    """While a run steps in the main thread (and ``enabled``): a first SIGINT (Ctrl-C) or SIGTERM (a batch
    system's end of the job, a plain ``kill``) asks it to stop after the current step (with ``what``), a second
    raises KeyboardInterrupt at once. A signal that the process ignores (SIGINT in a background job) stays
    ignored."""

    SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM") if hasattr(signal, n))

    def __init__(self, enabled: bool, what: str):
        self.requested = None  # the name of the signal that asked for the stop
        self.what = what
        self._old: dict = {}
        if enabled and threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                if signal.getsignal(sig) is not signal.SIG_IGN:
                    self._old[sig] = signal.signal(sig, self._on_signal)

    def _on_signal(self, signum, frame):
        if self.requested:
            raise KeyboardInterrupt
        self.requested = signal.Signals(signum).name
        by = "Ctrl-C" if signum == signal.SIGINT else self.requested
        print(f"\n{by}: stopping after this step with {self.what} ({by} again to stop at once)", file=sys.stderr,
              flush=True)

    def message(self, t: float, steps: int) -> str:
        how = "interrupted" if self.requested in (None, "SIGINT") else f"stopped by {self.requested}"
        return f"{how} at t = {t:.6g} s (step {steps})"

    def restore(self):
        for sig, old in self._old.items():
            signal.signal(sig, old if old is not None else
                          (signal.default_int_handler if sig == signal.SIGINT else signal.SIG_DFL))
        self._old = {}


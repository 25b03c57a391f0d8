"""Command line: ``python -m sph_taichi CONFIG [options]`` runs a scene;
``python -m sph_taichi render OUT [options]`` renders a finished run;
``python -m sph_taichi resume OUT [--set KEY=VALUE]`` goes on from a run's checkpoint;
``python -m sph_taichi status OUT`` says where the run in a folder stands;
``python -m sph_taichi plot OUT`` draws its diagnostics.png again (a preview while it runs).

Exit codes (contract.md): 0 success, 2 invalid config or arguments, 3 unstable, 1 other.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import signal
import sys
import threading
import time
import traceback
import warnings
from pathlib import Path

from . import __version__
from .checkpoint import RESUMABLE
from .config.loader import ConfigError, load_scene, scene_to_dict
from .output.logs import command, write_json
from .output.plot import plot_after_run
from .output.run_folder import remove_previews

EXIT_OK, EXIT_ERROR, EXIT_CONFIG, EXIT_UNSTABLE = 0, 1, 2, 3


class ArgumentError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # exit code 2 with one line, no usage dump
        raise ArgumentError(f"{self.prog}: {message}")


def _folder_name(text: str) -> str:
    """--out's value: an empty one (an unset shell variable, --out "") would put the run in the default folder."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"an empty folder name (got {text!r}); leave --out out for the default")
    return text


def run_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m sph_taichi", description="Run an SPH scene described by a YAML file.",
                epilog="Render a finished run with: python -m sph_taichi render OUT; go on from a run's "
                       "checkpoint with: python -m sph_taichi resume OUT; see where a run stands with: "
                       "python -m sph_taichi status OUT; draw its diagnostics (also while it runs) with: "
                       "python -m sph_taichi plot OUT")
    p.add_argument("config", help="scene YAML file")
    p.add_argument("--out", type=_folder_name, help="output folder (default runs/<config stem>/)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value, e.g. --set numerics.dx=0.004 (repeatable)")
    p.add_argument("--arch", choices=["cpu", "gpu", "cuda", "vulkan", "metal"], help="Taichi backend")
    p.add_argument("--precision", choices=["f32", "f64"], help="floating-point precision")
    p.add_argument("--check", action="store_true", help="validate, print derived numbers, run nothing")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--version", action="version", version=f"sph_taichi {__version__}")
    return p


def _say(quiet: bool, text: str) -> None:
    if not quiet:
        print(text, flush=True)


def _count(n: float) -> str:
    """A step count as a person reads it: digits with separators, and 1.2e+40 past a thousand billion (a scene
    whose numbers are off by powers of ten is read at a glance)."""
    return f"{n:,.0f}" if n < 1e12 else f"{n:.2g}"


def describe(params, counts: dict, max_steps: int | None = None) -> list[str]:
    P = params
    lines = [
        f"  particles: {counts['total']} ({counts['fluid']} fluid, {counts['wall']} wall"
        + "".join(f", {counts[k]} {k}" for k in ("inflow", "outflow") if counts.get(k)) + ")",
        f"  dx = {P.dx:g} m, h = {P.h:g} m (h/dx = {P.h / P.dx:g}), kernel {P.kernel}, C_mu = {P.c_mu:.4f}",
        f"  c0 = {P.c0:.4g} m/s ({P.c0_source})",
    ]
    for ph in P.phases:
        lines.append(f"  phase {ph.name}: rho0 = {ph.rho0:g} kg/m^3, mu = {ph.mu:g} Pa s, gamma = {ph.gamma:g}, "
                     f"B = {ph.B:.4g} Pa, m = {ph.mass:.4g} kg, fluid particles {counts.get('fluid_' + ph.name, 0)}")
    viscous = f"{P.dt_viscous:.3g} s"
    if P.viscous_factor != 1.0:  # numerics.integrator verlet: its own margin for the viscous terms
        viscous += f" (cfl_viscous {P.cfl_viscous:g} x {P.viscous_factor:.4g} for the {P.verlet_damping} leapfrog)"
    lines.append(f"  dt limits: acoustic {P.dt_acoustic:.3g} s, force {P.dt_force:.3g} s, viscous "
                 f"{viscous} -> {P.dt_initial:.3g} s ({P.dt_governing} governs)")
    sgs = "off"
    if P.sgs:
        sgs = f"on (Cs = {P.sgs_cs:g}"
        if P.sgs_mixing_length is not None:
            sgs += f", mixing length min(kappa d, {P.sgs_mixing_length:g} m) near solids, kappa = {P.sgs_kappa:g}"
        sgs += ")"
    lines.append(f"  formulation: continuity {P.continuity}, momentum {P.momentum}, SGS "
                 f"{sgs}, artificial viscosity alpha = "
                 f"{P.artificial_viscosity:g}, density diffusion delta = {P.density_diffusion:g}"
                 + (f", particle shifting A = {P.shifting:g}" if P.shifting > 0 else ""))
    integ = "midpoint (two walks)"
    if P.integrator == "verlet":
        damping = ", the damping of the walk before" if P.verlet_damping == "lagged" else ""
        integ = (f"verlet (one walk, filter nu = {P.verlet_filter:g}{damping}, "
                 + (f"an Euler step every {P.verlet_steps})" if P.verlet_steps else "an Euler first step)"))
    for name, u in P.sliding_walls:
        lines.append(f"  sliding wall {name}: velocity ({', '.join(f'{c:g}' for c in u)}) m/s, its particles in place")
    lines.append(f"  wall layers {P.wall_layers}; t_end = {P.t_end:g} s, output every {P.output_interval:g} s; "
                 f"{P.precision}; integrator {integ}")
    # an estimate from the start's limits: the acoustic step takes c0 + |v|, so the flow at u_ref (where the scene
    # has one: a given c0 needs none) shortens it, and the force and viscous limits follow the flow too
    lo = P.t_end / P.dt_initial
    line = f"  steps to t_end: about {_count(lo)} at the start's step ({counts['total'] * lo:.2g} particle-steps)"
    hi = P.t_end / min(P.cfl * P.h / (P.c0 + P.u_ref), P.dt_force, P.dt_viscous) if P.u_ref else lo
    if hi > 1.005 * lo:
        line += f", {_count(hi)} with the fastest particle at u_ref = {P.u_ref:.3g} m/s"
    if max_steps is not None and max_steps < hi:
        line += f"; numerics.max_steps stops the run at {max_steps:,}"
    lines.append(line)
    return lines


def cmd_run(argv: list[str]) -> int:
    args = run_parser().parse_args(argv)
    overrides = list(args.overrides)
    if args.arch:
        overrides.append(f"runtime.arch={args.arch}")
    if args.precision:
        overrides.append(f"numerics.precision={args.precision}")
    scene = load_scene(args.config, overrides)

    from .params import derive
    from .scene.build import build_particles

    try:
        params = derive(scene)
    except ConfigError as exc:
        raise ConfigError([f"{args.config}: {p}" for p in exc.problems]) from None
    for note in lattice_shortfalls(scene, params) + _late_stills(scene) + _late_probe_windows(scene) \
            + _late_stages(scene) + _probe_counts_unused(scene) + _solids_out_of_reach(scene, params) \
            + _output_interval_notes(scene, params):
        print(f"{args.config}: warning: {note}", file=sys.stderr)
    try:
        particles = build_particles(scene, params)
    except MemoryError:
        raise ConfigError([f"{args.config}: numerics.dx: {params.dx:g} m makes more particles than this machine's "
                           f"memory holds while the scene is built; a larger dx"]) from None
    for i, n in enumerate(particles.block_counts or []):
        if n == 0:
            print(f"{args.config}: warning: fluids.{i}: no particle: the block lies inside solids, under earlier "
                  f"blocks (where blocks overlap the first listed wins) or outside its where", file=sys.stderr)
    counts = particles.counts([p.name for p in params.phases])
    if counts["fluid"] == 0:
        raise ConfigError([f"{args.config}: fluids: no fluid particle survives (blocks inside solids?)"])
    from .solver import later_stage_problems, set_up_problems

    problems = set_up_problems(params, particles) + later_stage_problems(scene, particles)
    if problems:
        raise ConfigError([f"{args.config}: {p}" for p in problems])
    name = scene.name or Path(args.config).stem
    if args.check:
        print(f"{args.config}: valid scene '{name}'")
        print("\n".join(describe(params, counts, scene.numerics.max_steps)))
        return EXIT_OK

    out = Path(args.out) if args.out else Path("runs") / Path(args.config).stem
    from .output.lock import FolderLock
    from .output.run_folder import foreign_folder

    why = foreign_folder(out)
    if why:
        raise ConfigError([f"--out {out}: {why}"])

    with FolderLock(out, f"python -m sph_taichi {args.config}"):  # before anything in the folder changes
        return _run_new(args, scene, params, particles, counts, name, overrides, out)


def _run_new(args, scene, params, particles, counts, name, overrides, out: Path) -> int:
    """cmd_run's run into ``out``, whose lock it holds."""
    rt = _start_taichi(scene, params)
    from .output.run_folder import RunFolder
    from .simulation import Simulation

    started = time.strftime("%Y-%m-%dT%H:%M:%S")
    folder = None
    try:  # from the first change in the folder on, its summary says how the command ended
        folder = RunFolder(out, frames=scene.output.frames, compress=scene.output.compress)
        folder.write_summary({"status": "running", "started": started})
        folder.write_config(scene_to_dict(scene))
        info = {"scene": name, "config_file": str(args.config), "overrides": overrides, "started": started,
                "sph_taichi": __version__, "taichi": rt["taichi"],
                "taichi_frontend": "light" if rt["light_frontend"] else "taichi",
                "python": platform.python_version(), "backend": rt["arch"], "requested_arch": scene.runtime.arch,
                "threads": rt["threads"], "counts": counts, **params.to_dict()}
        folder.write_params(info)
        _say(args.quiet, f"sph_taichi {__version__}: scene '{name}' on {rt['arch']} ({params.precision}) -> {out}")
        _say(args.quiet, "\n".join(describe(params, counts, scene.numerics.max_steps)))
    except BaseException as exc:
        _stopped_in_set_up(out, folder, exc, started)
        raise
    return _run_and_report(args, str(args.config), scene, out, folder, started,
                           lambda: Simulation(scene, params, particles), None)


def _ended_by(exc: BaseException) -> dict:
    """The status, message and exit code of a command ended by ``exc``: a Ctrl-C or SIGTERM is "interrupted" (a
    SIGTERM's message says so), anything else an "error" named by its type; main() exits with the code."""
    code = EXIT_CONFIG if isinstance(exc, (ConfigError, ArgumentError)) else EXIT_ERROR
    if isinstance(exc, KeyboardInterrupt):
        return {"status": "interrupted", "message": str(exc) or "interrupted", "exit_code": code}
    return {"status": "error", "message": f"{type(exc).__name__}: {exc}", "exit_code": code}


def _finish(folder, summary: dict, code: int) -> int:
    """summary.json once more with the command's exit status, the last thing a run writes: a render after the run
    that fails is exit 1 where the run's own status is ok."""
    summary["exit_code"] = code
    folder.write_summary(summary)
    return code


def _stopped_in_set_up(out: Path, folder, exc: BaseException, started: str, **extra) -> None:
    """summary.json after a Ctrl-C, a SIGTERM or a failure (a full disk) while a run or resume sets up its
    folder, before its time loop: interrupted or error with the reason, never "running" or nothing."""
    said = _ended_by(exc)
    try:
        write_json(out / "summary.json", {"status": said["status"], "started": started, **extra,
                                          "message": said["message"], "exit_code": said["exit_code"]})
    except OSError:  # a folder that cannot be written: the error under way says why
        pass
    if folder is not None:
        folder.close_after_error()


def lattice_shortfalls(scene, params, tolerance: float = 0.01) -> list[str]:
    """Fluid blocks whose lattice (the builder's cell-centred points dx apart) fills less than their size by more
    than ``tolerance``: a dx that does not divide the block's edges loses the rest of the fluid silently (the dam
    break at dx = 0.02 m holds 8 % less water than its column)."""
    from .scene.geometry import lattice_count

    out = []
    for i, f in enumerate(scene.fluids):
        filled = math.prod(lattice_count(L, params.dx) * params.dx / L for L in f.size if L > 0)
        if filled < 1.0 - tolerance:
            out.append(f"fluids.{i}: its lattice at numerics.dx = {params.dx:g} m fills {100 * filled:.1f} % of its "
                       f"size {list(f.size)!r} m (the edges are not whole numbers of dx), so the {f.phase} holds "
                       f"{100 * (1 - filled):.1f} % less mass than the block")
    return out


def _late_stills(scene) -> list[str]:
    """Stills the render section asks for after t_end: the run leaves them out (a warning, as a shorter t_end given
    with --set for a quick look is no error)."""
    r = scene.render
    late = [t for t in r.stills if t > scene.numerics.t_end * (1 + 1e-9)] if r is not None and r.enabled else []
    if not late:
        return []
    return [f"render.stills: {', '.join(f'{t:g}' for t in late)} s after numerics.t_end = {scene.numerics.t_end:g} s "
            f"will be left out"]


def _late_probe_windows(scene) -> list[str]:
    """Probes whose averaging window opens at or after t_end: their means would be NaN, with no sample (a warning,
    as for the stills: a resume may carry the run on into the window)."""
    t_end = scene.numerics.t_end
    return [f"probes.{i}.average: the window {p.average[0]:g} to {p.average[1]:g} s opens after numerics.t_end = "
            f"{t_end:g} s; its means will have no sample (NaN)"
            for i, p in enumerate(scene.probes) if p.average is not None and p.average[0] >= t_end * (1 - 1e-9)]


def _probe_counts_unused(scene) -> list[str]:
    """Probes given as points with counts other than the default: n counts a line's or a grid's points, and a
    list of points has its own (a warning: the resolved config.yaml of every run names the default n)."""
    from .config.schema import Probe

    default = Probe.model_fields["n"].default
    return [f"probes.{i}.n: {p.n!r} is not used beside points (it counts the points of a line or a grid); the "
            f"probe samples its {len(p.points)} points" for i, p in enumerate(scene.probes)
            if p.points is not None and list(p.n) != list(default)]


def _solids_out_of_reach(scene, params) -> list[str]:
    """Solids that lie wholly outside the domain, farther than the support from it (with the regions of the first
    stage): no fluid ever reaches them, and their wall particles only cost time (a warning: a solid may be kept
    in a scene for a later change of its domain)."""
    import numpy as np

    from .config.validate import _fmt
    from .scene.build import solids_of

    lo, hi = np.asarray(params.domain_lo, float), np.asarray(params.domain_hi, float)
    out = []
    for i, solid in enumerate(solids_of(scene, params)):
        slo, shi = (np.asarray(v, float) for v in solid.bbox(params.wall_thickness))
        if np.any(slo > hi + params.support) or np.any(shi < lo - params.support):
            out.append(f"solids.{i}: lies wholly outside the domain [{_fmt(lo)}] to [{_fmt(hi)}] m (its walls span "
                       f"[{_fmt(slo)}] to [{_fmt(shi)}] m): no fluid reaches it, and its wall particles only cost "
                       f"time")
    return out


def _output_interval_notes(scene, params) -> list[str]:
    """An output interval shorter than the step at the start: every step is cut to land on an output time, and the
    run writes a frame at each (a warning, as it may be meant). One longer than the run, which writes its start
    and end only, is what a short trial run with --set numerics.t_end gives, and is not warned of."""
    interval, t_end, dt = params.output_interval, params.t_end, params.dt_initial
    if interval < dt * (1 - 1e-9):
        frames = f"about {t_end / interval:,.0f} frames" if scene.output.frames else "a diagnostics row at each"
        return [f"output.interval: {interval:g} s is shorter than the step at the start ({dt:.3g} s, "
                f"{params.dt_governing}): every step will be cut to it, and the run writes {frames} to t_end = "
                f"{t_end:g} s"]
    return []


def _late_stages(scene) -> list[str]:
    """Stages that start at or after t_end: the run never reaches them (a warning, as for the stills)."""
    t_end = scene.numerics.t_end
    return [f"boundaries.stages.{i}: the {st.mode} stage starts at t = {st.t:g} s, not before numerics.t_end = "
            f"{t_end:g} s: the run will not reach it"
            for i, st in enumerate(scene.boundaries.stages) if i > 0 and st.t >= t_end * (1 - 1e-9)]


def _start_taichi(scene, params) -> dict:
    """Taichi started as the scene's runtime section asks, at the params' precision."""
    from .runtime import init_taichi

    return init_taichi(scene.runtime.arch, params.precision, scene.runtime.threads, scene.runtime.offline_cache,
                       fast_math=scene.runtime.fast_math, advanced_optimization=scene.runtime.advanced_optimization)


def _run_and_report(args, label: str, scene, out: Path, folder, started: str, make_sim, resume: dict | None) -> int:
    """Build the simulation (``make_sim``), run it into ``folder`` (whose summary says "running"), write the
    summary, say how it ended and render; the exit code. ``label`` names the run in messages (the config, or the
    folder of a resume)."""
    summary = {"status": "error", "started": started}
    sim = None
    try:
        sim = make_sim()
        summary["setup_s"] = sim.setup_s
        mode = "serial" if sim.solver.serial_light else "parallel"
        walk = "once" if sim.solver.pair_once else "gather"
        _say(args.quiet, f"  compiled and initialised in {sim.setup_s:.1f} s (light passes {mode}, "
                         f"momentum pairs {walk})")
        summary = sim.run(folder, progress=not args.quiet, resume=resume, graceful_interrupt=True)
    except BaseException as exc:
        summary.update(_ended_by(exc))
        if sim is not None:  # how far it got
            summary.update(t=sim.t, steps=sim.steps)
        if isinstance(exc, KeyboardInterrupt):  # a Ctrl-C or SIGTERM that no graceful stop took: at once
            summary["stopped_at_once"] = True
        folder.write_summary(summary)
        if isinstance(exc, Exception):  # not after a second Ctrl-C or SIGTERM, which asked to stop at once
            try:
                remove_previews(out)
                plot_after_run(out)
            except KeyboardInterrupt:  # while the picture is drawn: at once, the run's error kept in the summary
                _finish(folder, {**summary, "stopped_at_once": True}, EXIT_ERROR)
                raise
        raise
    summary["started"] = started
    summary["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S")
    folder.write_summary(summary)
    try:
        return _after_run(args, label, scene, out, folder, summary)
    except KeyboardInterrupt:  # while the picture or the render was drawn (the run's own handler is gone): at once
        summary["stopped_at_once"] = True
        _finish(folder, summary, EXIT_ERROR)
        raise


def _after_run(args, label: str, scene, out: Path, folder, summary: dict) -> int:
    """What follows a run whose summary is written: the picture, what it says on stderr, the render; the exit
    code, written into summary.json (_finish)."""
    remove_previews(out)
    if not summary.get("stopped_at_once"):  # a second Ctrl-C or SIGTERM asked to stop at once: no picture
        plot_after_run(out)
    kept = scene.output.checkpoint and (out / "checkpoint.npz").is_file()
    if summary["status"] == "capacity":
        print(f"{label}: {summary['message']}", file=sys.stderr)
        return _finish(folder, summary, EXIT_ERROR)
    if summary["status"] == "interrupted":
        print(f"{label}: {summary['message']}", file=sys.stderr)
        if kept:
            print(f"  go on with: {command('resume', out)}", file=sys.stderr)
        return _finish(folder, summary, EXIT_ERROR)
    # the render section renders what was saved, also the frames kept by an unstable run
    render = scene.render is not None and scene.render.enabled and scene.output.frames
    if summary["status"] == "unstable":
        print(f"{label}: {summary['message']}", file=sys.stderr)
        kept_frames = folder.frames.entries if folder.frames is not None else []
        frames = f"frames up to t = {kept_frames[-1][0]:.6g} s" if kept_frames else "no frames"
        print(f"  the run stopped at t = {summary['t']:.6g} s; {frames} and unstable.vtp are in {out}",
              file=sys.stderr)
        if kept:
            print(f"  its checkpoint is the last output before: {command('resume', out)} "
                  f"--set numerics.cfl=... goes on from there", file=sys.stderr)
        if render:
            from .output.render import render_after_run

            render_after_run(out, args.quiet)
        return _finish(folder, summary, EXIT_UNSTABLE)
    if summary.get("stopped_by") == "max_steps":  # as the config asked, but short of t_end: said even with --quiet
        print(f"{label}: {summary['message']}; go on with: {command('resume', out)} --set numerics.max_steps=..."
              if kept else f"{label}: {summary['message']}", file=sys.stderr)
    _say(args.quiet, f"done: t = {summary['t']:.4g} s in {summary['steps']} steps, {summary['loop_s']:.1f} s "
                     f"({summary['particle_steps_per_s'] / 1e6:.2f} M particle-steps/s, "
                     f"{summary['wall_s_per_simulated_s']:.1f} s per simulated s); results in {out}"
                     + (" (diagnostics.png: the run at a glance)" if (out / "diagnostics.png").is_file() else ""))
    for ev in [e for e in summary.get("stages", []) if e["stage"] == "periodic"]:  # what the switch left out
        built = f"; its solver built in {ev['setup_s']:.1f} s of the loop's time" if "setup_s" in ev else ""
        _say(args.quiet, f"  stage {ev['stage']} from t = {ev['t']:.4g} s: {ev['fluid_particles']:,} of "
                         f"{ev['fluid_before']:,} fluid particles kept (those in the period), "
                         f"{ev['dropped_region_particles']:,} particles outside it dropped{built}")
    for name, why in summary.get("removed", {}).items():
        if sum(why.values()):
            _say(args.quiet, f"  deleted {sum(why.values())} {name} particles (guard.remove_escaped, air.prune_every): "
                             + ", ".join(f"{k} {v}" for k, v in why.items()))
    if render:
        from .output.render import render_after_run

        return _finish(folder, summary, render_after_run(out, args.quiet))
    return _finish(folder, summary, EXIT_OK)


def resume_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m sph_taichi resume",
                description="Go on with a run from the checkpoint.npz in its folder (written at every output "
                            "time): after a crash or a Ctrl-C, after an unstable end (from the last output before "
                            "it), or past its t_end.")
    p.add_argument("out", help="the run's folder")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="change one of " + ", ".join(RESUMABLE) + " (repeatable)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def _flat(d: dict, prefix: str = "") -> dict:
    """A config as dotted keys, into lists of mappings too (phases.0.rho0), so that a resume names the key that
    changed; lists of numbers (a point, a window) stay values."""
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        elif isinstance(v, list) and v and all(isinstance(e, dict) for e in v):
            out[f"{prefix}{k}.length"] = len(v)
            for i, e in enumerate(v):
                out.update(_flat(e, f"{prefix}{k}.{i}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _resumable(key: str) -> bool:
    return any(key == r or key.startswith(r + ".") for r in RESUMABLE)


def cmd_resume(argv: list[str]) -> int:
    """``python -m sph_taichi resume OUT``: the run in OUT goes on from its checkpoint."""
    args = resume_parser().parse_args(argv)
    out = Path(args.out)
    config = out / "config.yaml"
    ck = out / "checkpoint.npz"
    problems = [f"{o}: a resume can change only {', '.join(RESUMABLE)} (the rest is compiled in or held in the "
                f"checkpoint)" for o in args.overrides if not _resumable(o.split("=", 1)[0].strip())]
    if not config.is_file():
        problems.append(f"{out}: no config.yaml, so not a run folder")
    elif not ck.is_file():
        problems.append(f"{out}: no checkpoint.npz to go on from (output.checkpoint is false, or the run stopped "
                        f"before its first output)")
    if problems:
        raise ConfigError(problems)
    from .output.lock import FolderLock

    with FolderLock(out, command("resume", out)):  # before the checkpoint is read
        return _resume(args, out, config, ck)


def _resume(args, out: Path, config: Path, ck: Path) -> int:
    """cmd_resume's run in ``out``, whose lock it holds."""
    from .checkpoint import read

    try:
        meta, arrays = read(ck)
    except ValueError as exc:
        raise ConfigError([str(exc)]) from None
    own = load_scene(config)  # the run's config as its folder has it
    overrides = list(args.overrides)
    if own.output.interval is None and not any(o.split("=", 1)[0].strip() == "output.interval" for o in overrides):
        # a null interval is t_end / 50: keep the run's own as t_end changes
        overrides.append(f"output.interval={meta['loop']['interval']!r}")
    scene = load_scene(config, overrides)
    was, now = _flat(meta["config"]), _flat(scene_to_dict(own))
    changed = sorted(k for k in set(was) | set(now) if was.get(k) != now.get(k) and not _resumable(k))
    if changed:
        raise ConfigError([f"{config}: {k} is {now.get(k)!r} here and {was.get(k)!r} in the checkpoint; a resume "
                           f"takes the run's own config (change only {', '.join(RESUMABLE)} with --set)"
                           for k in changed])
    t, t_end, steps = meta["solver"]["t"], scene.numerics.t_end, meta["solver"]["steps"]
    if t >= t_end * (1 - 1e-12):
        raise ConfigError([f"numerics.t_end: the run is at t = {t:.6g} s already (t_end = {t_end:g}); give a "
                           f"later one with --set numerics.t_end=... (got {t_end:g})"])
    max_steps = scene.numerics.max_steps
    if max_steps is not None and steps >= max_steps:
        raise ConfigError([f"numerics.max_steps: the run has taken {steps} steps already (max_steps counts them "
                           f"all); give more, or null, with --set numerics.max_steps=... (got {max_steps})"])
    from .params import derive, stages_of

    try:
        params = derive(scene, stages_of(scene)[int(meta["stage_index"])][1])
    except ConfigError as exc:
        raise ConfigError([f"{config}: {p}" for p in exc.problems]) from None
    rt = _start_taichi(scene, params)
    from .output.run_folder import RunFolder
    from .simulation import Simulation

    try:  # built before the folder is touched: a checkpoint this build cannot take leaves the run as it was
        sim = Simulation.from_checkpoint(scene, meta, arrays, out)
    except (ValueError, KeyError, TypeError) as exc:
        raise ConfigError([f"{ck}: this build cannot go on from it ({type(exc).__name__}: {exc})"]) from None
    del arrays
    loop = meta["loop"]
    started = time.strftime("%Y-%m-%dT%H:%M:%S")
    at = {"t": t, "step": steps, "overrides": overrides, "started": started, "backend": rt["arch"],
          "threads": rt["threads"], "sph_taichi": __version__}
    before = (out / "summary.json").read_bytes() if (out / "summary.json").is_file() else None
    write_json(out / "summary.json", {"status": "running", "started": started, "resumed_at": at})  # first
    folder = None
    try:
        folder = RunFolder(out, frames=scene.output.frames, compress=scene.output.compress,
                           resume={"out_index": loop["out_index"], "entries": loop["entries"], "step": steps})
        folder.write_config(scene_to_dict(scene))
        try:
            info = json.loads((out / "params.json").read_text())
        except (OSError, ValueError):
            info = {}
        info.update(params.to_dict())  # the step limits may have changed (numerics.cfl*)
        info["resumes"] = info.get("resumes", []) + [at]
        folder.write_params(info)
        _say(args.quiet, f"sph_taichi {__version__}: resuming {out} at t = {t:.6g} s (step {steps}) "
                         f"to t_end = {t_end:g} s on {rt['arch']} ({params.precision})")
    except BaseException as exc:
        if folder is None and isinstance(exc, ConfigError):  # refused before it changed anything
            if before is not None:  # the folder's own summary again
                (out / "summary.json").write_bytes(before)
        else:  # a signal or a failure while the folder is trimmed or written: not left "running"
            _stopped_in_set_up(out, folder, exc, started, resumed_at=at)
        raise
    return _run_and_report(args, str(out), scene, out, folder, started, lambda: sim, loop)


class _Terminated(KeyboardInterrupt):
    """SIGTERM outside a run's time loop (while Taichi compiles, during a render)."""

    def __str__(self):
        return "stopped by SIGTERM"


def _on_sigterm(signum, frame):
    raise _Terminated


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    # SIGTERM stops the command as Ctrl-C does: within a run's time loop after the current step, with a checkpoint
    # (simulation._StopOnInterrupt), elsewhere at once with the summary saying interrupted, not left "running"
    term = signal.getsignal(signal.SIGTERM) if hasattr(signal, "SIGTERM") else None
    own = term is signal.SIG_DFL and threading.current_thread() is threading.main_thread()
    if own:
        signal.signal(signal.SIGTERM, _on_sigterm)
    formatting = warnings.formatwarning  # a warning reads as one line for the user, not a source excerpt
    warnings.formatwarning = lambda message, category, filename, lineno, line=None: f"warning: {message}\n"
    try:
        if argv and argv[0] == "render":
            from .output.render import cmd_render

            return cmd_render(argv[1:])
        if argv and argv[0] == "resume":
            return cmd_resume(argv[1:])
        if argv and argv[0] == "status":
            from .output.status import cmd_status

            return cmd_status(argv[1:])
        if argv and argv[0] == "plot":
            from .output.plot import cmd_plot

            return cmd_plot(argv[1:])
        return cmd_run(argv)
    except (ConfigError, ArgumentError) as exc:
        for line in (exc.problems if isinstance(exc, ConfigError) else [str(exc)]):
            print(line, file=sys.stderr)
        return EXIT_CONFIG
    except KeyboardInterrupt as exc:
        print("terminated (SIGTERM)" if isinstance(exc, _Terminated) else "interrupted", file=sys.stderr)
        return EXIT_ERROR
    except BrokenPipeError:  # the reader of stdout went away (status ... | head): stop quietly, as a shell tool does
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # so that exit's flush fails no more
        except (OSError, ValueError):
            pass
        return EXIT_ERROR
    except Exception:
        traceback.print_exc()
        return EXIT_ERROR
    finally:
        warnings.formatwarning = formatting
        if own:
            signal.signal(signal.SIGTERM, term)

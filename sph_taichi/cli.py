"""Command line: ``python -m sph_taichi CONFIG [options]`` runs a scene;
``python -m sph_taichi render OUT [options]`` renders a finished run.

Exit codes (contract.md): 0 success, 2 invalid config or arguments, 3 unstable, 1 other.
"""
from __future__ import annotations

import argparse
import platform
import sys
import time
import traceback
from pathlib import Path

from . import __version__
from .config.loader import ConfigError, load_scene, scene_to_dict

EXIT_OK, EXIT_ERROR, EXIT_CONFIG, EXIT_UNSTABLE = 0, 1, 2, 3


class ArgumentError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # exit code 2 with one line, no usage dump
        raise ArgumentError(f"{self.prog}: {message}")


def run_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m sph_taichi", description="Run an SPH scene described by a YAML file.",
                epilog="Render a finished run with: python -m sph_taichi render OUT")
    p.add_argument("config", help="scene YAML file")
    p.add_argument("--out", help="output folder (default runs/<config stem>/)")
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


def describe(params, counts: dict) -> list[str]:
    P = params
    lines = [
        f"  particles: {counts['total']} ({counts['fluid']} fluid, {counts['wall']} wall)",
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
    particles = build_particles(scene, params)
    counts = particles.counts([p.name for p in params.phases])
    if counts["fluid"] == 0:
        raise ConfigError([f"{args.config}: fluids: no fluid particle survives (blocks inside solids?)"])
    name = scene.name or Path(args.config).stem
    if args.check:
        print(f"{args.config}: valid scene '{name}'")
        print("\n".join(describe(params, counts)))
        return EXIT_OK

    out = Path(args.out) if args.out else Path("runs") / Path(args.config).stem
    from .runtime import init_taichi

    rt = init_taichi(scene.runtime.arch, params.precision, scene.runtime.threads, scene.runtime.offline_cache,
                     fast_math=scene.runtime.fast_math,
                     advanced_optimization=scene.runtime.advanced_optimization)
    from .output.run_folder import RunFolder
    from .simulation import Simulation

    folder = RunFolder(out, frames=scene.output.frames, compress=scene.output.compress)
    started = time.strftime("%Y-%m-%dT%H:%M:%S")
    folder.write_config(scene_to_dict(scene))
    info = {"scene": name, "config_file": str(args.config), "overrides": overrides, "started": started,
            "sph_taichi": __version__, "taichi": rt["taichi"],
            "taichi_frontend": "light" if rt["light_frontend"] else "taichi", "python": platform.python_version(),
            "backend": rt["arch"], "requested_arch": scene.runtime.arch, "threads": rt["threads"],
            "counts": counts, **params.to_dict()}
    folder.write_params(info)
    folder.write_summary({"status": "running", "started": started})
    _say(args.quiet, f"sph_taichi {__version__}: scene '{name}' on {rt['arch']} ({params.precision}) -> {out}")
    _say(args.quiet, "\n".join(describe(params, counts)))
    summary = {"status": "error", "started": started}
    try:
        sim = Simulation(scene, params, particles)
        summary["setup_s"] = sim.setup_s
        mode = "serial" if sim.solver.serial_light else "parallel"
        walk = "once" if sim.solver.pair_once else "gather"
        _say(args.quiet, f"  compiled and initialised in {sim.setup_s:.1f} s (light passes {mode}, "
                         f"momentum pairs {walk})")
        summary = sim.run(folder, progress=not args.quiet)
    except BaseException as exc:
        summary.update({"status": "interrupted" if isinstance(exc, KeyboardInterrupt) else "error",
                        "message": f"{type(exc).__name__}: {exc}"})
        folder.write_summary(summary)
        raise
    summary["started"] = started
    summary["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S")
    folder.write_summary(summary)
    if summary["status"] == "capacity":
        print(f"{args.config}: {summary['message']}", file=sys.stderr)
        return EXIT_ERROR
    if summary["status"] == "interrupted":
        print(f"{args.config}: {summary['message']}", file=sys.stderr)
        return EXIT_ERROR
    # the render section renders what was saved, also the frames kept by an unstable run
    render = scene.render is not None and scene.render.enabled and scene.output.frames
    if summary["status"] == "unstable":
        print(f"{args.config}: {summary['message']}", file=sys.stderr)
        print(f"  the run stopped; frames up to t = {summary['t']:.6g} s and unstable.vtp are in {out}",
              file=sys.stderr)
        if render:
            from .output.render import render_after_run

            render_after_run(out, args.quiet)
        return EXIT_UNSTABLE
    _say(args.quiet, f"done: t = {summary['t']:.4g} s in {summary['steps']} steps, {summary['loop_s']:.1f} s "
                     f"({summary['particle_steps_per_s'] / 1e6:.2f} M particle-steps/s, "
                     f"{summary['wall_s_per_simulated_s']:.1f} s per simulated s); results in {out}")
    for name, why in summary.get("removed", {}).items():
        if sum(why.values()):
            _say(args.quiet, f"  deleted {sum(why.values())} {name} particles (guard.remove_escaped, air.prune_every): "
                             + ", ".join(f"{k} {v}" for k, v in why.items()))
    if render:
        from .output.render import render_after_run

        return render_after_run(out, args.quiet)
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if argv and argv[0] == "render":
            from .output.render import cmd_render

            return cmd_render(argv[1:])
        return cmd_run(argv)
    except (ConfigError, ArgumentError) as exc:
        for line in (exc.problems if isinstance(exc, ConfigError) else [str(exc)]):
            print(line, file=sys.stderr)
        return EXIT_CONFIG
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_ERROR
    except Exception:
        traceback.print_exc()
        return EXIT_ERROR

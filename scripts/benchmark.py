"""Accuracy against cost: a matrix of validation cases x resolutions x numerical options, each
run in a fresh process, with its wall time, steps, particle-steps per second, peak memory and
its error against the case's reference.

    python scripts/benchmark.py --quick                 # a few minutes: coarse, few options, short runs
    python scripts/benchmark.py                         # the full matrix (see below for its cost)
    python scripts/benchmark.py --cases dam_break poiseuille --jobs 1 --out /tmp/bench
    python scripts/benchmark.py --reference             # the dam break's reference fronts (a/dx = 146)
    python scripts/benchmark.py --reference --res 292   # finer ones, kept beside those (~30 min)
    python scripts/benchmark.py --cases dam_break --kernels wendland_c2 --momenta shipped --h-over-dx 2 --merge

Cases and their errors (the reference tables are in ../shared/data):

- hydrostatic: configs/hydrostatic.yaml; largest deviation of the row-averaged pressure from
  rho0 g (H - y) at t_end, over rho0 g H (as scripts/validate_hydrostatic.py).
- poiseuille: configs/poiseuille.yaml; largest deviation of the row-averaged velocity from the
  start-up series solution (analysis.poiseuille_series) at t_end, over its peak.
- taylor_green: doubly periodic unit box, Re = 100, U = 1, rho0 = 1, c0 = 10 (no config file;
  built here with scene_from_dict); RMS relative error of E/E0 against exp(2 b t) at the times
  of taylor_green_Re100_decay.csv up to t_end. Options include numerics.background_pressure.
- dam_break: configs/dam_break.yaml; RMS relative error of the surge front Z = x/a against
  Martin and Moyce's Table 2 with the best time shift in [-0.5, 0.5] (error) and unshifted
  (error_alt), as analysis.front_error; error_ref: the RMS relative difference of Z(T), unshifted,
  from the reference fronts at the finest resolution in docs/dam_break_reference.json, which
  `python scripts/benchmark.py --reference [--res R]` makes: two runs at a/dx = R (146: about
  3 min each on two threads; 292: 12 to 16 min), added to those at other resolutions. The next
  coarser resolution there says how far the reference is from converged. The experiment's error
  does not fall with resolution; error_ref does, and has a Pareto front of its own.
- two_layer: configs/two_layer.yaml (density ratio 1000, at rest); largest interface spread
  max - min of analysis.interface_heights over the run, in metres (flat is exact).

Options axes: numerics.momentum, numerics.kernel, numerics.precision and runtime.arch (cpu, and
gpu when Taichi finds one). The full matrix is the Cartesian product of the resolutions and
these axes for every case. The quick mode runs two coarse resolutions with the options as
shipped, and at the coarser one each other option value alone.

Cost of the full matrix: 356 runs on the CPU (hydrostatic 48, poiseuille 64, taylor_green 144
with its three variants: plain, background pressure, particle shifting; dam_break 64, two_layer
36), the largest of ~10^8 particle-steps. Measured 2026-12-15 on this 2-core machine: poiseuille
and two_layer 74 min, hydrostatic 46 min, dam_break 24 min (two batches at a time with --jobs 1
each), taylor_green 38 min alone with --jobs 2. Use --cases to split it,
with --merge so that each part adds its cases to the tables of the others.
Outputs go to docs/ (or --out): benchmarks.csv and .json, images/benchmark_<case>_pareto.png
and _convergence.png and the `full` section of benchmarks.md; --quick writes
benchmarks_quick.csv/.json, images/benchmark_quick_<case>_*.png and the `quick` section.
"""
from __future__ import annotations

import argparse
import csv
import datetime
import itertools
import json
import math
import multiprocessing as mp
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

CONFIGS = ROOT / "configs"
A_DAM = 0.146  # column width of configs/dam_break.yaml
L_POIS, NU_POIS, F_POIS = 1.0e-3, 1.0e-6, 2.0e-4
MOMENTA = ("paper", "textbook", "volume", "hu_adams")
KERNELS = ("cubic_spline", "wendland_c2")
PRECISIONS = ("f32", "f64")

# resolution: the number that sets dx (res_kind says which), the shipped value first in "ship"
CASES = {
    "hydrostatic": {
        "res_kind": "dx [m]", "full": (0.05, 0.025, 0.0125), "quick": (0.1, 0.05), "ship": 0.025,
        "t_end": 5.0, "t_end_quick": 1.5, "momenta": MOMENTA, "quick_momenta": ("hu_adams",),
        "error": "max |p - rho0 g (H - y)| / (rho0 g H) at t_end", "error_alt": "mean of the same",
    },
    "poiseuille": {
        "res_kind": "L/dx", "full": (10, 20, 40, 80), "quick": (10, 20), "ship": 40,
        "t_end": 0.5, "t_end_quick": 0.2, "momenta": MOMENTA, "quick_momenta": ("textbook",),
        "error": "max |u - u_series| / max u_series at t_end (tau = nu t / L^2)",
        "error_alt": "mean |u - u_series| / max u_series",
    },
    "taylor_green": {
        "res_kind": "L/dx", "full": (25, 50, 100), "quick": (16, 24), "ship": 50,
        "t_end": 1.0, "t_end_quick": 0.4, "momenta": MOMENTA, "quick_momenta": ("volume",),
        "error": "RMS of (E/E0 - exp(2bt)) / exp(2bt) at the table times <= t_end",
        "error_alt": "measured decay rate / exact decay rate - 1 (fit of log E/E0)",
    },
    "dam_break": {
        "res_kind": "a/dx", "full": (10, 20, 40, 73), "quick": (8, 12), "ship": 73,
        "t_end": 0.3, "t_end_quick": 0.3, "momenta": MOMENTA, "quick_momenta": ("hu_adams",),
        "error": "RMS relative error of Z = x/a, best shift in T (Martin and Moyce, Table 2)",
        "error_alt": "the same unshifted",
    },
    "two_layer": {
        "res_kind": "dx [m]", "full": (0.02, 0.01, 0.005), "quick": (0.04, 0.02), "ship": 0.005,
        "t_end": 1.0, "t_end_quick": 0.3, "momenta": ("hu_adams", "volume", "paper"), "quick_momenta": ("volume",),
        "error": "max over time of (max - min) interface height [m]", "error_alt": "the same in dx",
    },
}
SHIPPED_MOMENTUM = {"hydrostatic": "paper", "poiseuille": "paper", "taylor_green": "paper",
                    "dam_break": "paper", "two_layer": "hu_adams"}
TG = {"U": 1.0, "L": 1.0, "rho0": 1.0, "Re": 100.0}
SHIFT_A = 6.0  # numerics.shifting of the Taylor-Green variant with particle shifting

COLUMNS = ["case", "res", "dx", "momentum", "kernel", "precision", "arch", "background_pressure", "shifting",
           "h_over_dx", "default",
           "status", "t_end", "t_reached", "particles", "steps", "loop_s", "warmup_s", "run_s", "setup_s",
           "process_s",
           "particle_steps_per_s", "steady_particle_steps_per_s", "peak_rss_mb", "error", "error_alt", "error_ref",
           "note",
           "message"]


# ---------------------------------------------------------------------------- runs (in a worker)
def common_overrides(spec: dict) -> list[str]:
    extra = [f"numerics.shifting={spec['shifting']!r}"] if spec.get("shifting") else []
    extra += list(spec.get("overrides", ()))  # config overrides of a study outside the matrix
    if spec.get("h_over_dx"):
        extra.append(f"numerics.h_over_dx={spec['h_over_dx']!r}")
    return extra + [f"numerics.dx={spec['dx']!r}", f"numerics.t_end={spec['t_end']!r}",
            f"numerics.momentum={spec['momentum']}", f"numerics.kernel={spec['kernel']}",
            f"numerics.precision={spec['precision']}", f"runtime.arch={spec['arch']}",
            f"runtime.threads={spec.get('threads', 1)}",
            "output.frames=false"]


class Clock:
    """Observer that keeps the wall time and step of each output, for the steady-state rate;
    ``extra`` holds what a case adds to its run's record (the dam break's front history)."""

    def __init__(self):
        self.marks = []
        self.extra = {}

    def __call__(self, sim, snap):
        self.marks.append((time.perf_counter(), sim.steps, len(snap["x"])))

    def steady_rate(self) -> float:
        # from the first output after t = 0 (kernels loaded or compiled) to the last
        if len(self.marks) < 3:
            return math.nan
        (t1, s1, n1), (t2, s2, _) = self.marks[1], self.marks[-1]
        return n1 * (s2 - s1) / (t2 - t1) if t2 > t1 else math.nan

    def warmup_s(self) -> float:
        """Time of the first output interval beyond what its steps take at the steady rate:
        kernel compilation (cold offline cache) or loading (warm cache) on the first calls."""
        if len(self.marks) < 3:
            return 0.0
        (t0, s0, _), (t1, s1, _), (t2, s2, _) = self.marks[0], self.marks[1], self.marks[-1]
        per_step = (t2 - t1) / (s2 - s1) if s2 > s1 else 0.0
        return max(0.0, (t1 - t0) - (s1 - s0) * per_step)


def run_hydrostatic(spec, clock):
    from sph_taichi.analysis import row_profile
    from sph_taichi.config import load_scene
    from sph_taichi.simulation import Simulation

    ov = common_overrides(spec) + [f"output.interval={spec['t_end'] / 5!r}"]
    scene = load_scene(CONFIGS / "hydrostatic.yaml", ov)
    H, floor = scene.fluids[0].size[1], scene.fluids[0].min[1]
    g, rho0 = float(np.linalg.norm(scene.gravity)), scene.phases[0].rho0
    last = {}

    def observe(sim, snap):
        fluid = snap["kind"] == 0
        y, p = row_profile(snap["x"][fluid, 1].astype(np.float64), snap["p"][fluid].astype(np.float64),
                           sim.params.dx, origin=floor)
        err = np.abs(p - rho0 * g * (floor + H - y)) / (rho0 * g * H)
        last.update(max=float(err.max()), mean=float(err.mean()))

    sim = Simulation(scene)
    summary = sim.run(progress=False, observers=(clock, observe))
    return sim, summary, last.get("max", math.nan), last.get("mean", math.nan), ""


def run_poiseuille(spec, clock):
    from sph_taichi.analysis import poiseuille_series, row_profile
    from sph_taichi.config import load_scene
    from sph_taichi.simulation import Simulation

    dx = spec["dx"]
    # 3 link cells along the periodic axis (the flow does not depend on x): 10 dx holds them at the
    # config's h/dx = 1.5 with the skin shrunk to about 0.2 h; a batch at another h/dx gets 3 cells
    # of 2h + the default skin
    length = 10 * dx
    if spec.get("h_over_dx"):
        from sph_taichi.config.schema import Numerics

        cell = 2.0 + Numerics.model_fields["link_cell_skin"].default  # in h
        length = max(10, math.ceil(3 * cell * spec["h_over_dx"])) * dx
    ov = common_overrides(spec) + [f"domain.max.0={length!r}", f"solids.0.size.0={length!r}",
                                   f"fluids.0.size.0={length!r}", f"output.interval={spec['t_end'] / 5!r}"]
    scene = load_scene(CONFIGS / "poiseuille.yaml", ov)
    vref = F_POIS * L_POIS**2 / (8 * NU_POIS)
    t_scale = L_POIS**2 / NU_POIS
    last = {}

    def observe(sim, snap):
        fluid = snap["kind"] == 0
        y, u = row_profile(snap["x"][fluid, 1].astype(np.float64), snap["v"][fluid, 0].astype(np.float64) / vref,
                           sim.params.dx)
        tau = sim.t / t_scale
        if tau <= 0:
            return
        exact = poiseuille_series(y / L_POIS, tau)
        peak = float(poiseuille_series(np.linspace(0, 1, 201), tau).max())
        last.update(max=float(np.abs(u - exact).max() / peak), mean=float(np.abs(u - exact).mean() / peak),
                    tau=tau)

    sim = Simulation(scene)
    summary = sim.run(progress=False, observers=(clock, observe))
    return sim, summary, last.get("max", math.nan), last.get("mean", math.nan), f"tau = {last.get('tau', 0):.3g}"


def taylor_green_scene(spec):
    from sph_taichi.scene.taylor_green import taylor_green_scene as scene

    return scene(spec["dx"], spec["t_end"], L=TG["L"], U=TG["U"], rho0=TG["rho0"], Re=TG["Re"],
                 numerics={"momentum": spec["momentum"], "kernel": spec["kernel"], "precision": spec["precision"],
                           "background_pressure": spec["background_pressure"],
                           "shifting": spec.get("shifting", 0.0),
                           **({"h_over_dx": spec["h_over_dx"]} if spec.get("h_over_dx") else {})},
                 runtime={"arch": spec["arch"], "threads": 1})


def run_taylor_green(spec, clock):
    from sph_taichi.analysis import data_path, read_reference_csv
    from sph_taichi.scene.taylor_green import taylor_green_start
    from sph_taichi.simulation import Simulation

    scene = taylor_green_scene(spec)
    params, particles = taylor_green_start(scene, L=TG["L"], U=TG["U"])
    ph = params.phases[0]
    ref = read_reference_csv(data_path("taylor_green_Re100_decay.csv"))
    series = []

    def observe(sim, snap):
        v = snap["v"].astype(np.float64)
        series.append((sim.t, float(0.5 * ph.mass * np.sum(v * v))))

    sim = Simulation(scene, params, particles)
    summary = sim.run(progress=False, observers=(clock, observe))
    t = np.array([s[0] for s in series])
    E = np.array([s[1] for s in series])
    sel = (ref["t"] > 0) & (ref["t"] <= t[-1] + 1e-9)
    if len(t) < 2 or not sel.any() or summary["status"] != "ok":
        return sim, summary, math.nan, math.nan, ""
    ratio = np.interp(ref["t"][sel], t, E / E[0])
    exact = ref["KE_over_KE0"][sel]
    rel = (ratio - exact) / exact
    b = -8 * math.pi**2 / TG["Re"]
    fit = np.polyfit(ref["t"][sel], np.log(ratio), 1)[0] / 2 if sel.sum() > 1 else math.nan
    note = f"E/E0 at t = {ref['t'][sel][-1]:.2g}: {ratio[-1]:.4f} (exact {exact[-1]:.4f}); max rel {np.abs(rel).max():.3g}"
    return sim, summary, float(np.sqrt(np.mean(rel**2))), float(fit / b - 1), note


def run_dam_break(spec, clock):
    from sph_taichi.analysis import front_error, surge_front
    from sph_taichi.config import load_scene
    from sph_taichi.simulation import Simulation

    scene = load_scene(CONFIGS / "dam_break.yaml", common_overrides(spec) + ["output.interval=0.005"])
    times, fronts = [], []

    def observe(sim, snap):
        times.append(sim.t)
        fronts.append(surge_front(snap, sim.params.dx))

    sim = Simulation(scene)
    if spec.get("jitter"):  # a perturbed start (scripts/benchmark_repeats.py): the spread of a set's error
        from _common import jitter_fluid

        jitter_fluid(sim.solver, spec["jitter"], spec.get("seed", 0))
    summary = sim.run(progress=False, observers=(clock, observe))
    scale = math.sqrt(2 * 9.81 / A_DAM)
    # the front history, for the error against the reference front (error_ref, set in the report)
    clock.extra["front_T"] = [round(t * scale, 6) for t in times]
    clock.extra["front_Z"] = [round(f / A_DAM, 6) for f in fronts]
    if summary["status"] != "ok" or len(times) < 3:
        return sim, summary, math.nan, math.nan, ""
    T_last = times[-1] * scale
    res = front_error(times, fronts, A_DAM, t_range=(0.8, min(3.3, T_last)), max_shift=0.5)
    return sim, summary, res["rms_shifted"], res["rms"], f"best shift {res['shift']:+.3f} in T"


def run_two_layer(spec, clock):
    from sph_taichi.analysis import interface_heights
    from sph_taichi.config import load_scene
    from sph_taichi.simulation import Simulation

    scene = load_scene(CONFIGS / "two_layer.yaml", common_overrides(spec) + ["output.interval=0.05"])
    spread = [0.0]

    def observe(sim, snap):
        _, tops = interface_heights(snap, sim.params.dx, heavy=0, x_range=(0.0, 0.4))
        if tops.size:
            spread.append(float(tops.max() - tops.min()))

    sim = Simulation(scene)
    summary = sim.run(progress=False, observers=(clock, observe))
    worst = max(spread)
    return sim, summary, worst, worst / spec["dx"], ""


RUNNERS = {"hydrostatic": run_hydrostatic, "poiseuille": run_poiseuille, "taylor_green": run_taylor_green,
           "dam_break": run_dam_break, "two_layer": run_two_layer}


def run_one(spec: dict) -> dict:
    """One run, in its own process: its cost, its error and its peak memory."""
    import sph_taichi  # noqa: F401  (quiet Taichi start-up)

    t0 = time.perf_counter()
    rec = dict(spec)
    clock = Clock()
    try:
        sim, summary, err, err_alt, note = RUNNERS[spec["case"]](spec, clock)
    except Exception as exc:  # noqa: BLE001  (a failed set-up is a result too)
        rec.update(status="error", message=f"{type(exc).__name__}: {exc}"[:300], error=math.nan,
                   error_alt=math.nan, process_s=time.perf_counter() - t0,
                   peak_rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
        return rec
    ok = summary["status"] == "ok"
    rec.update(status=summary["status"], message=summary.get("message", "")[:300], t_reached=summary["t"],
               particles=summary["n_particles"], steps=summary["steps"], loop_s=summary["loop_s"],
               setup_s=summary["setup_s"], particle_steps_per_s=summary["particle_steps_per_s"],
               warmup_s=clock.warmup_s(), run_s=summary["loop_s"] - clock.warmup_s(),
               steady_particle_steps_per_s=clock.steady_rate(),
               error=err if ok else math.nan, error_alt=err_alt if ok else math.nan, note=note,
               process_s=time.perf_counter() - t0,
               peak_rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, **clock.extra)
    rec["arch"] = spec["arch"] if spec["arch"] == "cpu" else f"{spec['arch']} ({_running_arch()})"
    del sim
    return rec


def _running_arch() -> str:
    from sph_taichi.runtime import _current

    return _current["arch"] if _current else "?"


# ---------------------------------------------------------------------------- the plan
def dx_of(case: str, res: float) -> float:
    if case == "poiseuille":
        return L_POIS / res
    if case == "taylor_green":
        return TG["L"] / res
    if case == "dam_break":
        return A_DAM / res
    return float(res)


def background_for(case: str, which: str) -> float:
    """Taylor-Green: 0, or B = rho0 c0^2 / gamma (Tait pressure then never below zero)."""
    if case != "taylor_green" or which == "0":
        return 0.0
    c0 = 10.0 * TG["U"]
    return TG["rho0"] * c0**2 / 7.0


def make_spec(case, res, t_end, momentum, kernel, precision, arch, variant=("0", 0.0)) -> dict:
    """variant: (background pressure "0" or "B", numerics.shifting A)."""
    pb, shift = variant
    default = (momentum == SHIPPED_MOMENTUM[case] and kernel == "cubic_spline" and precision == "f32"
               and arch == "cpu" and pb == "0" and shift == 0.0)
    return {"case": case, "res": res, "dx": dx_of(case, res), "t_end": t_end, "momentum": momentum,
            "kernel": kernel, "precision": precision, "arch": arch,
            "background_pressure": background_for(case, pb), "shifting": shift, "default": default}


def restricted(todo: list[dict], args) -> list[dict]:
    """The plan cut to --momenta / --kernels / --precisions, and every run at --h-over-dx (a batch
    of its own: such runs are not the shipped options, and --merge keeps the others beside them)."""
    def keep(spec):
        momenta = args.momenta and [SHIPPED_MOMENTUM[spec["case"]] if m == "shipped" else m for m in args.momenta]
        return ((not momenta or spec["momentum"] in momenta) and (not args.kernels or spec["kernel"] in args.kernels)
                and (not args.precisions or spec["precision"] in args.precisions))

    out = [spec for spec in todo if keep(spec)]
    if args.h_over_dx:
        out = [{**spec, "h_over_dx": args.h_over_dx, "default": False} for spec in out]
    return out


def plan(cases, quick: bool, arches) -> list[dict]:
    out = []
    for case in cases:
        spec = CASES[case]
        ship_m = SHIPPED_MOMENTUM[case]
        # Taylor-Green: also with the background pressure, and with particle shifting
        variants = (("0", 0.0), ("B", 0.0), ("0", SHIFT_A)) if case == "taylor_green" else (("0", 0.0),)
        if quick:
            t_end = spec["t_end_quick"]
            coarse = spec["quick"][0]
            for res in spec["quick"]:
                out.append(make_spec(case, res, t_end, ship_m, "cubic_spline", "f32", "cpu"))
            for m in spec["quick_momenta"]:
                out.append(make_spec(case, coarse, t_end, m, "cubic_spline", "f32", "cpu"))
            out.append(make_spec(case, coarse, t_end, ship_m, "wendland_c2", "f32", "cpu"))
            out.append(make_spec(case, coarse, t_end, ship_m, "cubic_spline", "f64", "cpu"))
            for variant in variants[1:]:
                out.append(make_spec(case, coarse, t_end, ship_m, "cubic_spline", "f32", "cpu", variant))
            for arch in arches[1:]:
                out.append(make_spec(case, coarse, t_end, ship_m, "cubic_spline", "f32", arch))
        else:
            for res, m, k, prec, arch, variant in itertools.product(spec["full"], spec["momenta"], KERNELS,
                                                                    PRECISIONS, arches, variants):
                out.append(make_spec(case, res, spec["t_end"], m, k, prec, arch, variant))
    return out


# ---------------------------------------------------------------------------- the reference front
# Martin and Moyce's front does not tell resolutions apart (the error stays at 1.5-3 % from a/dx = 10
# to 73), so the dam break also gets error_ref: the RMS relative difference of its front history from
# that of runs two or four times as fine as the shipped one, with two option sets far apart (momentum
# form and kernel), averaged; half their difference is one part of the reference's own uncertainty,
# the difference from the next coarser pair of runs the other.
REF_RES = 146  # a/dx of the reference runs by default (dx = 1 mm); --res 292 for the finer ones
REF_OPTIONS = (("paper", "cubic_spline", "f32"), ("hu_adams", "wendland_c2", "f32"))
REF_FILE = "dam_break_reference.json"
REF_T_RANGE = (0.8, 3.3)  # T = t sqrt(2 g / a), the range of the comparison with Martin and Moyce
REF_KEYS = ("momentum", "kernel", "precision", "arch", "res", "dx", "threads", "particles", "steps", "loop_s", "error",
            "error_alt", "note", "front_T", "front_Z")


def av_walls(spec: dict) -> bool:
    """numerics.artificial_viscosity_walls of the dam-break scene of ``spec`` (the config and its
    overrides): whether the no-slip walls take part in the artificial viscosity."""
    from sph_taichi.config import load_scene

    return load_scene(CONFIGS / "dam_break.yaml", common_overrides(spec)).numerics.artificial_viscosity_walls


def walls_text(ref: dict) -> str:
    """How the reference runs treated the walls in the artificial viscosity (files made before the
    key was recorded had the walls in: the key's default, and no config set it then)."""
    seen = {r.get("artificial_viscosity_walls", True) for r in ref["runs"]}
    if seen == {True}:
        return "the walls in the artificial viscosity"
    if seen == {False}:
        return "the walls out of the artificial viscosity"
    return "runs with and without the walls in the artificial viscosity"


def run_reference(args) -> int:
    """The dam break at a/dx = args.res with each of REF_OPTIONS, written to <out>/REF_FILE. Runs
    at other resolutions already in that file are kept (the finest is the reference; the next
    coarser says how far from converged it is); those at this resolution are replaced."""
    started = time.perf_counter()
    todo = []
    for momentum, kernel, precision in REF_OPTIONS:
        spec = make_spec("dam_break", args.res, CASES["dam_break"]["t_end"], momentum, kernel, precision, "cpu")
        spec["threads"] = args.threads
        todo.append(spec)
    print(f"reference fronts: {len(todo)} dam-break runs at a/dx = {args.res:g}, {args.threads} threads each",
          flush=True)
    meta = {"command": " ".join(["python", "scripts/benchmark.py", *args.argv]),
            "date": datetime.date.today().isoformat(), "machine": machine()}
    runs = []
    with mp.get_context("spawn").Pool(1, maxtasksperchild=1) as pool:
        for spec, rec in zip(todo, pool.imap(run_one, todo)):
            print(f"  {label(rec):28s} {rec['status']:8s} {rec.get('particles', '-')} particles, "
                  f"{rec.get('steps', '-')} steps, loop {fmt(rec.get('loop_s'), '.1f')} s, front error against "
                  f"Martin and Moyce {fmt(rec['error'])}", flush=True)
            if rec["status"] != "ok" or not rec.get("front_T"):
                print(f"reference run {label(rec)} did not finish: {rec.get('message', '')}; nothing written",
                      file=sys.stderr)
                return 1
            runs.append({**{k: rec.get(k) for k in REF_KEYS}, "command": meta["command"], "date": meta["date"],
                         "artificial_viscosity_walls": av_walls(spec)})
    meta["elapsed_s"] = time.perf_counter() - started
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / REF_FILE
    kept = []
    if path.is_file():  # only this folder's file: a reference in docs/ is not copied into another --out
        old = json.loads(path.read_text())
        made_by = {k: old.get("meta", {}).get(k) for k in ("command", "date")}  # runs kept from older files
        kept = [{**made_by, **r} for r in old["runs"] if r["res"] != runs[0]["res"]]
    tmp = path.with_suffix(".json.part")
    tmp.write_text(json.dumps({"meta": meta, "runs": kept + runs}, indent=1))
    tmp.replace(path)  # never a half-written reference
    ref = load_reference(args.out)
    print(f"wrote {path}; at a/dx = {args.res:g} the two fronts differ by {100 * front_spread(runs, ref['T']):.2f} % "
          f"RMS (half their difference); the reference is a/dx = {ref['res']:g}", flush=True)
    if ref["coarser"] is not None:
        c = ref["coarser"]
        print(f"the reference's mean front differs from that at a/dx = {c['res']:g} by "
              f"{100 * c['difference']:.2f} % RMS")
    return 0


def rms_relative(Z: np.ndarray, Z_ref: np.ndarray) -> float:
    """RMS over the times of (Z - Z_ref) / Z_ref."""
    return float(np.sqrt(np.mean(((Z - Z_ref) / Z_ref) ** 2)))


def fronts(runs: list[dict], T: np.ndarray) -> np.ndarray:
    """The runs' fronts Z at the times T, one row per run."""
    return np.array([np.interp(T, r["front_T"], r["front_Z"]) for r in runs])


def mean_front(runs: list[dict], T: np.ndarray) -> np.ndarray:
    return fronts(runs, T).mean(axis=0)


def front_spread(runs: list[dict], T: np.ndarray) -> float:
    """RMS over T of half the runs' difference relative to their mean front."""
    Zs = fronts(runs, T)
    mean = Zs.mean(axis=0)
    return rms_relative(mean + 0.5 * (Zs.max(axis=0) - Zs.min(axis=0)), mean)


def load_reference(out: Path) -> dict | None:
    """The reference front from <out>/REF_FILE, else from docs/ (None if neither has one): the mean
    of the runs at the finest resolution in the file, at the first such run's output times within
    REF_T_RANGE; ``spread``, the RMS of half those runs' difference relative to that mean; and
    ``coarser``, the next coarser resolution's runs with ``difference``, the RMS relative
    difference of their mean front from the reference's (None if the file has one resolution):
    at first order in dx, as far as the reference itself is from the converged front."""
    for folder in (out, ROOT / "docs"):
        path = folder / REF_FILE
        if path.is_file():
            break
    else:
        return None
    data = json.loads(path.read_text())
    by_res = {}
    for r in data["runs"]:
        by_res.setdefault(r["res"], []).append(r)
    levels = sorted(by_res, reverse=True)
    runs = by_res[levels[0]]
    T = np.asarray(runs[0]["front_T"], dtype=float)
    T = T[(T >= REF_T_RANGE[0]) & (T <= REF_T_RANGE[1])]
    Z = mean_front(runs, T)
    coarser = None
    if len(levels) > 1:
        c = by_res[levels[1]]
        coarser = {"res": levels[1], "runs": c, "difference": rms_relative(mean_front(c, T), Z)}
    return {"T": T, "Z": Z, "spread": front_spread(runs, T), "path": path, "meta": data["meta"], "runs": runs,
            "res": levels[0], "coarser": coarser}


def reference_error(r: dict, ref: dict) -> float:
    """RMS relative difference of a run's front Z(T) from the reference's, at the reference's
    times that the run reached (nan for a failed run or fewer than 3 such times)."""
    front = found_front(r)
    if front is None:
        return math.nan
    T, Z = front
    sel = (ref["T"] >= T.min()) & (ref["T"] <= T.max())
    if sel.sum() < 3:
        return math.nan
    return rms_relative(np.interp(ref["T"][sel], T, Z), ref["Z"][sel])


def found_front(r: dict) -> tuple[np.ndarray, np.ndarray] | None:
    """A finished run's front history (T, Z) at the times its front was found (a front that was
    not found is nan, or None from JSON); None for a failed run or fewer than 2 such times."""
    if r.get("status") != "ok" or not r.get("front_T"):
        return None
    T = np.asarray(r["front_T"], dtype=float)
    Z = np.asarray(r["front_Z"], dtype=float)
    ok = np.isfinite(Z)
    return (T[ok], Z[ok]) if ok.sum() >= 2 else None


def front_lags(sel: list[dict], ref: dict) -> list[dict]:
    """How far the dam-break fronts are from the reference's, in particle spacings of each run
    ((Z - Z_ref) a/dx, since Z = x/a), per resolution, for the runs at the config's own h/dx that
    reached every reference time: ``rms`` (min, median, max over the option sets) of the RMS over T,
    ``mean`` the median of the mean signed lag, and ``spread`` the median over T of the standard
    deviation of the option sets' fronts (None with fewer than 2 sets)."""
    by_res: dict = {}
    for r in sel:
        front = None if r.get("h_over_dx") else found_front(r)
        if front is None or front[0].min() > ref["T"].min() or front[0].max() < ref["T"].max():
            continue
        by_res.setdefault(r["res"], []).append(np.interp(ref["T"], *front))
    out = []
    for res in sorted(by_res):
        lag = (np.array(by_res[res]) - ref["Z"]) * res
        rms = np.sqrt(np.mean(lag ** 2, axis=1))
        out.append({"res": res, "n": len(rms), "rms": (float(rms.min()), float(np.median(rms)), float(rms.max())),
                    "mean": float(np.median(lag.mean(axis=1))),
                    "spread": float(np.median(lag.std(axis=0))) if len(rms) > 1 else None})
    return out


def mean_lag_dx(run: dict, ref: dict) -> float:
    """One run's mean of (Z - Z_ref) a/dx over the reference's times, at any h/dx (negative: behind it);
    nan if its front did not span those times."""
    front = found_front(run)
    if front is None or front[0].min() > ref["T"].min() or front[0].max() < ref["T"].max():
        return math.nan
    return float(np.mean((np.interp(ref["T"], *front) - ref["Z"]) * run["res"]))


def run_fronts(pool, todo: list[dict], ref: dict | None, describe) -> list[dict]:
    """The dam-break runs of a study outside the matrix, in ``pool``: each record with its error_ref and
    lag_dx (nan without a reference), ``describe(record)`` printed as each run ends."""
    rows = []
    for rec in pool.imap(run_one, todo):
        rec["error_ref"] = reference_error(rec, ref) if ref is not None else math.nan
        rec["lag_dx"] = mean_lag_dx(rec, ref) if ref is not None else math.nan
        rows.append(rec)
        print(describe(rec), flush=True)
    return rows


def attach_reference_errors(rows: list[dict], ref: dict | None) -> None:
    for r in rows:
        if r["case"] == "dam_break":
            r["error_ref"] = reference_error(r, ref) if ref is not None else math.nan


def gpu_available() -> bool:
    """Whether Taichi starts a GPU backend here (asked in a separate process)."""
    code = ("import os; os.environ['TI_LOG_LEVEL']='error'; os.environ['ENABLE_TAICHI_HEADER_PRINT']='False'; import taichi as ti; ti.init(arch=ti.gpu); "
            "print(str(ti.lang.impl.current_cfg().arch).split('.')[-1])")
    try:
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)
    except (OSError, subprocess.TimeoutExpired):
        return False
    lines = out.stdout.strip().splitlines()
    return bool(lines) and lines[-1] not in ("x64", "arm64")


# ---------------------------------------------------------------------------- analysis
def label(r: dict) -> str:
    parts = [r["momentum"], "wendland" if r["kernel"] == "wendland_c2" else "cubic", r["precision"]]
    if r["arch"] != "cpu":
        parts.append(r["arch"].split()[0])
    if r.get("background_pressure"):
        parts.append(f"pb={r['background_pressure']:.3g}")
    if r.get("shifting"):
        parts.append(f"shift={r['shifting']:g}")
    if r.get("h_over_dx"):
        parts.append(f"h={r['h_over_dx']:g}dx")
    return "/".join(parts)


ERROR_KEYS = ("error", "error_alt", "error_ref")
TIME = "run_s"  # the cost axis: loop wall time less the first calls' compile or load


def usable(r: dict, key: str = "error") -> bool:
    """A finished run with a positive, finite error ``key`` (error, or the dam break's error_ref)."""
    return r.get("status") == "ok" and isinstance(r.get(key), float) and math.isfinite(r[key]) and r[key] > 0


def pareto(rows: list[dict], key: str = "error") -> list[dict]:
    """Runs not beaten by another in both run time (TIME) and error. Differences within TIE
    (relative) count as equal: timings on a shared machine scatter by several per cent."""
    pts = [r for r in rows if usable(r, key)]
    return sorted([r for r in pts if not any(beats(o, r, key) for o in pts)], key=lambda r: r[TIME])


TIE = 0.1


def beats(o: dict, r: dict, key: str = "error") -> bool:
    """o is no worse than r in time and error (within TIE) and clearly better in one of them."""
    if o is r:
        return False
    no_worse = o[TIME] <= r[TIME] * (1 + TIE) and o[key] <= r[key] * (1 + TIE)
    return no_worse and (o[TIME] < r[TIME] * (1 - TIE) or o[key] < r[key] * (1 - TIE))


def observed_order(rows: list[dict], key: str = "error") -> float:
    """Slope of log(error) against log(dx) over the usable runs (nan for fewer than 2 spacings)."""
    pts = sorted({(r["dx"], r[key]) for r in rows if usable(r, key)})
    if len({p[0] for p in pts}) < 2:
        return math.nan
    x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.polyfit(x, y, 1)[0])


def fmt(v, f=".3g") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, f)


def figures(case: str, rows: list[dict], images: Path, prefix: str, key: str = "error",
            title: str | None = None) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    images.mkdir(parents=True, exist_ok=True)
    spec = CASES[case]
    labels = list(dict.fromkeys(label(r) for r in rows))
    colours = {lab: plt.cm.tab20(i % 20) for i, lab in enumerate(labels)}
    res_values = sorted({r["res"] for r in rows}, key=lambda v: dx_of(case, v), reverse=True)
    markers = dict(zip(res_values, "osD^v<>p*h"))
    out = {}

    fig, ax = plt.subplots(figsize=(9, 4.5))
    suffix = "" if key == "error" else "_" + key.removeprefix("error_")
    title = title or spec["error"]
    for r in rows:
        if usable(r, key):
            ax.scatter(r[TIME], r[key], color=colours[label(r)], marker=markers[r["res"]], s=36, zorder=3)
            if r["default"]:
                ax.scatter(r[TIME], r[key], facecolors="none", edgecolors="k", s=160, zorder=4)
    front = pareto(rows, key)
    if front:
        ax.step([r[TIME] for r in front], [r[key] for r in front], where="post", color="k", lw=1,
                label="Pareto front", zorder=2)
    for lab in labels:
        ax.scatter([], [], color=colours[lab], marker="o", label=lab)
    for res in res_values:
        ax.scatter([], [], color="grey", marker=markers[res], label=f"{spec['res_kind']} = {res:g}")
    ax.scatter([], [], facecolors="none", edgecolors="k", s=160, label="shipped options")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("run time [s] (loop wall time less kernel compile/load)")
    ax.set_ylabel("error")
    ax.set_title(f"{case}: {title}", fontsize=8)
    ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    ax.grid(True, which="both", alpha=0.3)
    name = f"benchmark_{prefix}{case}_pareto{suffix}.png"
    fig.savefig(images / name, dpi=100, bbox_inches="tight")
    plt.close(fig)
    out["pareto"] = name

    fig, ax = plt.subplots(figsize=(6, 4.5))
    for lab in labels:
        sel = sorted([r for r in rows if label(r) == lab and usable(r, key)], key=lambda r: r["dx"])
        if not sel:
            continue
        p = observed_order(sel, key)
        ax.plot([r["dx"] for r in sel], [r[key] for r in sel], "o-", color=colours[lab],
                label=f"{lab} (order {fmt(p, '.2f')})")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("dx [m]")
    ax.set_ylabel("error")
    ax.set_title(f"{case}: {title}\nagainst dx, fitted observed order", fontsize=8)
    ax.legend(fontsize=6)
    ax.grid(True, which="both", alpha=0.3)
    name = f"benchmark_{prefix}{case}_convergence{suffix}.png"
    fig.savefig(images / name, dpi=100, bbox_inches="tight")
    plt.close(fig)
    out["convergence"] = name
    return out


def default_verdict(case: str, rows: list[dict], key: str = "error") -> str:
    front = pareto(rows, key)
    defaults = [r for r in rows if r["default"]]
    if not defaults:
        return "No run with the shipped options."
    lines = []
    for d in sorted(defaults, key=lambda r: r["dx"], reverse=True):
        where = f"{CASES[case]['res_kind']} = {d['res']:g}"
        if not usable(d, key):
            lines.append(f"shipped options at {where}: {d['status']} ({d.get('message', '')[:80]}), not on the front")
            continue
        if any(d is f for f in front):
            lines.append(f"shipped options at {where} (error {fmt(d[key])}, {d[TIME]:.2f} s): on the front")
            continue
        better = [o for o in rows if usable(o, key) and beats(o, d, key)]
        best = min(better, key=lambda o: o[key])
        lines.append(f"shipped options at {where} (error {fmt(d[key])}, {d[TIME]:.2f} s): dominated, e.g. "
                     f"by {label(best)} at {CASES[case]['res_kind']} = {best['res']:g} (error {fmt(best[key])}, "
                     f"{best[TIME]:.2f} s)")
    return "; ".join(lines) + "."


def _plain_twin(rows: list[dict], r: dict) -> dict | None:
    """The run of the same resolution and options as r without background pressure or shifting."""
    return next((o for o in rows if not o["background_pressure"] and not o.get("shifting")
                 and o["dx"] == r["dx"] and o["momentum"] == r["momentum"] and o["kernel"] == r["kernel"]
                 and o["precision"] == r["precision"] and o["arch"] == r["arch"]
                 and o.get("h_over_dx") == r.get("h_over_dx")), None)


def background_comparison(rows: list[dict]) -> str:
    """Taylor-Green: the error with numerics.background_pressure, and with particle shifting,
    against the same run without either."""
    pairs, shifted = [], []
    for r in rows:
        twin = _plain_twin(rows, r)
        if twin is None:
            continue
        if r["background_pressure"] > 0:
            pairs.append(f"{label(twin)} at L/dx = {r['res']:g}: {fmt(r['error'])} with p_b = "
                         f"{r['background_pressure']:.3g} Pa against {fmt(twin['error'])} without")
        if r.get("shifting"):
            shifted.append(f"{label(twin)} at L/dx = {r['res']:g}: {fmt(r['error'])} with A = {r['shifting']:g} "
                           f"against {fmt(twin['error'])} without")
    text = ("Background pressure (numerics.background_pressure = rho0 c0^2 / gamma, so that the Tait pressure "
            "stays positive): " + ("; ".join(pairs) if pairs else "no run with one") + ".")
    text += ("\n\nParticle shifting (numerics.shifting): " + ("; ".join(shifted) if shifted else "no run with it")
             + ".")
    for name, keep in (("without shifting", lambda r: not r.get("shifting")),
                       ("with shifting", lambda r: r.get("shifting"))):
        errs = [r["error"] for r in rows if usable(r) and keep(r)]
        if errs:
            text += f" Smallest RMS error {name}: {min(errs):.3g}."
    return text


def machine() -> str:
    from _common import cpu_name

    cpu = cpu_name()
    import taichi as ti

    return (f"{cpu}, {os.cpu_count()} cores visible, {platform.system()} {platform.release()}, Python "
            f"{platform.python_version()}, Taichi {'.'.join(map(str, ti.__version__))}")


def front_lines(case: str, sel: list[dict], key: str = "error") -> list[str]:
    """The observed order of each option set, the Pareto front and the shipped options' place on
    it, for the error ``key``."""
    orders = []
    for lab in dict.fromkeys(label(r) for r in sel):
        p = observed_order([r for r in sel if label(r) == lab], key)
        if math.isfinite(p):
            orders.append(f"{lab} {p:.2f}")
    first = "Observed order (slope of log error against log dx)" if key == "error" else f"Observed order of {key}"
    shipped = "Shipped options" if key == "error" else f"Shipped options ({key})"
    return [f"{first}: {', '.join(orders) or 'needs 2 spacings'}.", "",
            f"Pareto front (run time, {key}): "
            + (", ".join(f"{label(r)} at {r['res']:g}" for r in pareto(sel, key)) or "none") + ".", "",
            f"{shipped}: {default_verdict(case, sel, key)}", ""]


def reference_text(sel: list[dict], ref: dict | None, links: dict) -> list[str]:
    """The dam break against the reference front: what it is, the observed order, the Pareto
    front and the shipped options' place on it."""
    if ref is None:
        return [f"No reference front (`{REF_FILE}`; made by `python scripts/benchmark.py --reference`), so no "
                "error_ref.", ""]
    runs = ref["runs"]

    def made(group):
        return "; ".join(f"{label(r)}: {r['particles']:,} particles, {r['steps']:,} steps, {r['loop_s']:.0f} s on "
                         f"{r.get('threads') or 1} threads, front error against Martin and Moyce {fmt(r['error'])}"
                         for r in group)

    def how(group):
        return f"`{group[0].get('command', ref['meta']['command'])}`, {group[0].get('date', ref['meta']['date'])}"

    lines = [f"error_ref: RMS relative difference of Z(T) from the reference front, the mean of {len(runs)} runs at "
             f"a/dx = {ref['res']:g} ({made(runs)}; {how(runs)}; {walls_text(ref)}), at its "
             f"{len(ref['T'])} output times in {REF_T_RANGE[0]:g} <= T <= {REF_T_RANGE[1]:g}, unshifted. Half the "
             f"difference of the reference runs is {fmt(ref['spread'])} (RMS, relative): errors near that are not "
             "resolved."]
    c = ref["coarser"]
    if c is not None:
        lines[-1] += (f" The runs at a/dx = {c['res']:g} ({made(c['runs'])}; {how(c['runs'])}) "
                      f"have a mean front {fmt(c['difference'])} from the reference's: at first order in dx that is "
                      "also about how far the reference is from the converged front, so differences between errors "
                      "smaller than that are not resolved either.")
    lags = front_lags(sel, ref)
    if lags:
        lines += ["", "The fronts in particle spacings of each run, (Z - Z_ref) a/dx (the runs at the config's h/dx "
                  "that reached every reference time; the spread is the standard deviation of the option sets' "
                  "fronts at one time, median over T):", "",
                  "| a/dx | option sets | RMS lag over T [dx]: least / median / largest | mean signed lag [dx], "
                  "median | spread of the sets [dx] |", "|---|---|---|---|---|"]
        lines += [f"| {g['res']:g} | {g['n']} | {g['rms'][0]:.2f} / {g['rms'][1]:.2f} / {g['rms'][2]:.2f} | "
                  f"{g['mean']:+.2f} | {'-' if g['spread'] is None else format(g['spread'], '.2f')} |" for g in lags]
        lines += ["", "A lag of the same number of spacings at every resolution is an error of first order in dx. "
                  "Where the option sets lie within a fraction of a spacing of each other, their places rest on less "
                  "than the one-spacing step of the front's definition (the leading particle plus half a spacing)."]
    lines.append("")
    lines += front_lines("dam_break", sel, "error_ref")
    if "ref" in links:
        lines += [f"![dam_break Pareto, error_ref](images/{links['ref']['pareto']})",
                  f"![dam_break convergence, error_ref](images/{links['ref']['convergence']})", ""]
    return lines


def batch_run_count(b: dict, rows: list[dict], n_batches: int) -> int:
    """The runs of batch b among rows: those that carry its command, or for a batch from before the
    runs carried one, the runs of its cases at its h/dx that carry none."""
    own = sum(r.get("batch") == b["command"] for r in rows)
    if own or n_batches == 1:
        return own or len(rows)
    return sum(r["case"] in b.get("cases", ()) and r.get("h_over_dx") == b.get("h_over_dx") and not r.get("batch")
               for r in rows)


def other_work(batch: dict) -> bool:
    """Whether the load average says something beside the batch ran: before it, any load over 0.5; at
    its end, over the batch's own runs (one single-threaded process per job) plus 0.5."""
    return batch["load_start"] > 0.5 or batch["load_end"] > batch.get("jobs", 1) + 0.5


def report(rows, cases, quick, meta, links, doc_dir: Path, csv_name: str, ref: dict | None = None) -> str:
    from _common import markdown_table

    mode = "quick" if quick else "full"
    lines = [f"## Benchmarks ({mode})", ""]
    batches = meta.get("batches", [meta])
    for b in batches:
        n_b = batch_run_count(b, rows, len(batches))
        lines += [(f"Produced by `{b['command']}` on {b['date']} ({b['elapsed_s'] / 60:.1f} min in all, "
                   f"{n_b} runs, {b['jobs']} at a time, one Taichi CPU thread per run)."),
                  (f"Machine: {b['machine']}; load average {b['load_start']:.2f} at the start and "
                   f"{b['load_end']:.2f} at the end"
                   + (" (other work was running: wall times are indicative)." if other_work(b) else ".")),
                  f"Backends: {', '.join(b['arches'])}.", ""]
    lines += [
             "Every run is a fresh process. `loop` is the wall time of the time loop; it includes loading the "
             "compiled kernels from Taichi's offline cache (about 1 s) or compiling them when the cache is "
             "cold, and `run` is `loop` less that first-call time, estimated as the time of the first output "
             "interval beyond what its steps take at the rate of the rest of the run; the Pareto fronts use "
             f"`run`, with differences under {100 * TIE:.0f} % in time or error counted as ties. `steady` is the particle-steps per second from the first output after t = 0 to the "
             "end; memory is the process's peak resident set (ru_maxrss). `shipped` marks the options as the "
             "config ships them (formulation, cubic spline, f32, CPU)"
             + (" at the quick resolutions, not the config's dx." if quick else "; at the config's dx it is "
                "the default run."), ""]
    if quick:
        lines += [("Quick mode: coarse resolutions and short end times, so the errors are those of "
                  "under-resolved runs and say little about the shipped resolution. Most runs take well under a "
                  "second after the kernels load, so time differences between options of equal error (f32 "
                  "against f64 here) are mostly noise, and so are the Pareto verdicts that rest on them."), ""]
    for case in cases:
        sel = [r for r in rows if r["case"] == case]
        if not sel:
            continue
        spec = CASES[case]
        t_end = sel[0]["t_end"]
        lines += [f"### {case}", "", f"Error: {spec['error']}; error_alt: {spec['error_alt']}. t_end = {t_end:g} s.",
                  ""]
        with_ref = case == "dam_break"
        headers = [spec["res_kind"], "options", "shipped", "status", "particles", "steps", "loop [s]", "run [s]",
                   "steady [M p-steps/s]", "peak RSS [MB]", "error", "error_alt"]
        headers += (["error_ref"] if with_ref else []) + ["note"]
        body = []
        for r in sorted(sel, key=lambda r: (-r["dx"], label(r))):
            body.append([f"{r['res']:g}", label(r), "yes" if r["default"] else "", r["status"],
                         str(r.get("particles", "-")), str(r.get("steps", "-")),
                         fmt(r.get("loop_s"), ".2f"), fmt(r.get("run_s"), ".2f"),
                         fmt((r.get("steady_particle_steps_per_s") or math.nan) / 1e6, ".2f"),
                         fmt(r.get("peak_rss_mb"), ".0f"), fmt(r["error"]), fmt(r["error_alt"])]
                        + ([fmt(r.get("error_ref", math.nan))] if with_ref else [])
                        + [(r.get("note") or r.get("message", ""))[:90]])
        lines += [markdown_table(headers, body), ""]
        lines += front_lines(case, sel)
        if case == "taylor_green":
            lines += [background_comparison(sel), ""]
        if case in links:
            lines += [f"![{case} Pareto](images/{links[case]['pareto']})",
                      f"![{case} convergence](images/{links[case]['convergence']})", ""]
        if with_ref:
            lines += reference_text(sel, ref, links)
    lines.append(f"Raw data: `{csv_name}` and the matching `.json`.")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------- main
def _at_least_one(text: str) -> int:
    import argparse

    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"at least 1, got {n}")
    return n


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="coarse, few options, short runs (a few minutes)")
    ap.add_argument("--cases", nargs="+", choices=list(CASES), default=list(CASES))
    ap.add_argument("--jobs", type=_at_least_one, default=1,
                    help="runs at a time (default 1: timings want an idle machine)")
    from _common import out_folder
    ap.add_argument("--out", type=out_folder, default=ROOT / "docs",
                    help="folder for the CSV, JSON, benchmarks.md and images/ (default: docs/)")
    from _common import positive
    ap.add_argument("--limit", type=positive(int), default=None,
                    help="run only the first N runs of the plan (smoke tests)")
    ap.add_argument("--no-gpu", action="store_true", help="do not look for a GPU backend")
    ap.add_argument("--momenta", nargs="+", choices=[*MOMENTA, "shipped"],
                    help="only these momentum forms (shipped: each case's own)")
    ap.add_argument("--kernels", nargs="+", choices=list(KERNELS), help="only these kernels")
    ap.add_argument("--precisions", nargs="+", choices=list(PRECISIONS), help="only these precisions")
    ap.add_argument("--h-over-dx", type=float, default=None,
                    help="run at this h/dx instead of each config's own (1.3; 1.2 for the dam break, 1.5 for "
                         "poiseuille); with --merge the runs at other h/dx stay")
    ap.add_argument("--merge", action="store_true",
                    help="keep the other cases' runs of the earlier JSON in --out (the matrix run case by case)")
    ap.add_argument("--report-only", action="store_true",
                    help="rewrite the figures, the doc section and the tables (error_ref against the reference "
                         "front there now) from the JSON of an earlier run in --out")
    ap.add_argument("--reference", action="store_true",
                    help=f"run the dam break's reference fronts (a/dx = --res, {len(REF_OPTIONS)} option sets) into "
                         f"--out/{REF_FILE} beside its runs at other resolutions; error_ref compares with the finest")
    ap.add_argument("--res", type=float, default=REF_RES, help=f"a/dx of the reference runs (default {REF_RES})")
    ap.add_argument("--threads", type=int, default=2, help="Taichi CPU threads of each reference run (default 2)")
    args = ap.parse_args(argv)
    args.argv = sys.argv[1:] if argv is None else list(argv)
    if args.reference:
        import sph_taichi  # noqa: F401

        return run_reference(args)
    if args.report_only:  # error_ref is recomputed against the reference there now, so the tables too
        return write_outputs(args, *load_runs(args), write_data=True)
    import sph_taichi  # noqa: F401  (quiet Taichi start-up in this process too)

    started = time.perf_counter()
    load_start = os.getloadavg()[0]
    arches = ["cpu"] + ([] if args.no_gpu or not gpu_available() else ["gpu"])
    todo = restricted(plan(args.cases, args.quick, arches), args)
    if args.limit:
        todo = todo[: args.limit]
    if not todo:
        print("benchmark.py: no run of the matrix has these --cases, --momenta, --kernels and --precisions; "
              "nothing run, nothing written", file=sys.stderr)
        return 2
    print(f"{len(todo)} runs, {args.jobs} at a time, backends {arches}", flush=True)
    rows = []
    with mp.get_context("spawn").Pool(args.jobs, maxtasksperchild=1) as pool:
        for k, rec in enumerate(pool.imap(run_one, todo), 1):
            rows.append(rec)
            print(f"[{k}/{len(todo)}] {rec['case']:12s} {rec['res']:<7g} {label(rec):28s} {rec['status']:8s} "
                  f"loop {fmt(rec.get('loop_s'), '.2f')} s, error {fmt(rec['error'])} "
                  f"({rec['process_s']:.1f} s in all)", flush=True)
    meta = {"command": " ".join(["python", "scripts/benchmark.py", *sys.argv[1:]]) if argv is None
            else " ".join(["python", "scripts/benchmark.py", *argv]),
            "date": datetime.date.today().isoformat(), "machine": machine(), "jobs": args.jobs,
            "arches": arches, "load_start": load_start, "load_end": os.getloadavg()[0],
            "elapsed_s": time.perf_counter() - started, "quick": args.quick, "cases": list(args.cases),
            "h_over_dx": args.h_over_dx}
    for r in rows:  # which batch made each run, for the report and a later --merge
        r["batch"] = meta["command"]
    if args.merge:
        rows, meta = merged(args, rows, meta)
    return write_outputs(args, rows, meta, write_data=True)


def option_key(r: dict) -> tuple:
    """What makes two runs the same point of the matrix."""
    return (r["case"], r["res"], r["momentum"], r["kernel"], r["precision"], r["arch"],
            r.get("background_pressure") or 0.0, r.get("shifting") or 0.0, r.get("h_over_dx"))


def merged(args, rows, meta):
    """The rows of this run and those of the earlier JSON in --out that it did not run again (a run
    is replaced by one of the same case, resolution and options, h/dx included), so a matrix can
    be run case by case or a cut of it (--kernels ...) at a time. Each batch keeps its own
    command, date and load, and is dropped when none of its runs is left."""
    stem = "benchmarks_quick" if args.quick else "benchmarks"
    path = args.out / f"{stem}.json"
    if not path.exists():
        return rows, meta
    old = json.loads(path.read_text())
    again = {option_key(r) for r in rows}
    kept = [r for r in old["runs"] if option_key(r) not in again]
    kept = [{k: (math.nan if v is None and k in ERROR_KEYS else v) for k, v in r.items()} for r in kept]
    batches = []
    for b in old["meta"].get("batches", [old["meta"]]):
        if any(r.get("batch") == b["command"] for r in old["runs"]):  # its runs say they are its own
            if any(r.get("batch") == b["command"] for r in kept):
                batches.append(b)
            continue
        # a batch from before the runs carried their batch: its cases with runs at its h/dx left
        cases = [c for c in b.get("cases", sorted({r["case"] for r in kept}))
                 if any(r["case"] == c and r.get("h_over_dx") == b.get("h_over_dx") and not r.get("batch")
                        for r in kept)]
        if cases:
            batches.append({**b, "cases": cases})
    args.cases = [c for c in CASES if any(r["case"] == c for r in kept + rows)]
    return kept + rows, {"batches": batches + [meta]}


def load_runs(args):
    stem = "benchmarks_quick" if args.quick else "benchmarks"
    data = json.loads((args.out / f"{stem}.json").read_text())
    rows = [{k: (math.nan if v is None and k in ERROR_KEYS else v) for k, v in r.items()}
            for r in data["runs"]]
    args.cases = [c for c in CASES if any(r["case"] == c for r in rows)]
    return rows, data["meta"]


def write_outputs(args, rows, meta, write_data=False) -> int:
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    stem = "benchmarks_quick" if args.quick else "benchmarks"
    ref = load_reference(out)
    attach_reference_errors(rows, ref)
    if write_data:
        write_tables(out, stem, rows, meta)
    links = {}
    prefix = "quick_" if args.quick else ""
    for case in args.cases:
        sel = [r for r in rows if r["case"] == case]
        if sel:
            links[case] = figures(case, sel, out / "images", prefix)
        if case == "dam_break" and any(usable(r, "error_ref") for r in sel):
            what = f"RMS relative difference of Z = x/a from the reference front (a/dx = {ref['res']:g})"
            links["ref"] = figures(case, sel, out / "images", prefix, "error_ref", what)
    text = report(rows, args.cases, args.quick, meta, links, out, f"{stem}.csv", ref)
    from sph_taichi.analysis import write_doc_section

    path = write_doc_section(out / "benchmarks.md", "quick" if args.quick else "full", text,
                             intro="# Benchmarks\n\nAccuracy against cost, measured by `scripts/benchmark.py`; each "
                                   "section is replaced when the script runs again in that mode.\n\n")
    print(text)
    minutes = sum(b["elapsed_s"] for b in meta.get("batches", [meta])) / 60
    print(f"wrote {path} ({minutes:.1f} min of runs)", flush=True)
    return 0


def write_tables(out: Path, stem: str, rows: list[dict], meta: dict) -> None:
    with open(out / f"{stem}.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    clean = [{k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in r.items()} for r in rows]
    (out / f"{stem}.json").write_text(json.dumps({"meta": meta, "runs": clean}, indent=1))


if __name__ == "__main__":
    from _common import run_main

    raise SystemExit(run_main(main))

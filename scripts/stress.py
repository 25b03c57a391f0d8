"""Long runs and hard settings on the two-layer tank (configs/two_layer.yaml, water under air,
density ratio 1000, the shipped hu_adams + light + delta-SPH formulation): how long each run
lasts, and how far mass, total energy and the interface drift when it lasts to the end.

    python scripts/stress.py                 # dx = 0.01: 20 s of sloshing in f32 and f64, then
                                             # CFL, c0 factor and jitter sweeps over 2 s each
    python scripts/stress.py --quick         # dx = 0.02, 2 s of sloshing, short sweeps (< 3 min)
    python scripts/stress.py --t-end 5 --dx 0.02 --only slosh cfl

Every run starts from a standing wave: the water surface at y = 0.2 + a cos(pi x / L)
(a = 0.02 m, L = 0.4 m; period about 0.75 s), which sloshes freely under vertical gravity.
Sweeps: numerics.cfl up to its limit 1.0, numerics.c0_factor 5 to 20, fluid particle
positions jittered by up to a fraction of dx (uniform, fixed seed) before the run, f32
against f64. A run stops early when the guard finds it unstable; its time and message are
the time to failure. Measured: mass per phase (particle count x particle mass, so it changes
only when particles are deleted), total energy E = kinetic + potential (sum of m |v|^2 / 2 and
-m g.x over all fluid particles; the compression energy of the weakly compressible fluid is
not counted) against the wave's available potential energy E_w = (rho_w - rho_a) g a^2 L / 4,
the wave amplitude (cos fit of the interface heights, largest over the last period) and the interface roughness (RMS of the
heights about a 4-term cosine fit, in dx). Writes docs/stress.csv and the stress section of
docs/stability.md (quick: docs/stress_quick.csv, section stress_quick; --out moves both).
"""
from __future__ import annotations

import argparse
import csv
import datetime
import math
import multiprocessing as mp
import os
import platform
import resource
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

CONFIG = ROOT / "configs" / "two_layer.yaml"
L_TANK, DEPTH, AMPLITUDE = 0.4, 0.2, 0.02
PERIOD = 0.75  # of the mode-1 wave: omega^2 = g k tanh(k DEPTH), k = pi / L_TANK
AIR_FROM = 0.16  # lower edge of the air block: on the water's lattice for dx = 0.04, 0.02, 0.01, 0.005
COLUMNS = ["name", "group", "dx", "precision", "cfl", "c0_factor", "jitter_dx", "t_end", "status", "t_reached",
           "message", "particles", "steps", "loop_s", "mass_drift", "energy_drift_ew", "energy_min_ew",
           "energy_max_ew", "amplitude_ratio", "roughness_dx", "max_roughness_dx", "spread_dx", "max_speed_c0",
           "water_density_drift", "peak_rss_mb", "process_s"]


def overrides(case: dict) -> list[str]:
    return [f"numerics.dx={case['dx']!r}", f"numerics.t_end={case['t_end']!r}", f"numerics.cfl={case['cfl']!r}",
            f"numerics.c0_factor={case['c0_factor']!r}", f"numerics.precision={case['precision']}",
            f"fluids.0.where=y < {DEPTH} + {AMPLITUDE} * cos(pi * x / {L_TANK})",
            f"fluids.0.size.1={DEPTH + AMPLITUDE + case['dx']!r}",
            f"fluids.1.min.1={AIR_FROM!r}", f"fluids.1.size.1={L_TANK - AIR_FROM!r}",
            "output.frames=false", f"output.interval={case['interval']!r}",
            "runtime.threads=1"]


def interface_fit(snap: dict, dx: float):
    """Cosine fit of the water's top along x: amplitude of mode 1, RMS residual, max - min."""
    from sph_taichi.analysis import interface_heights

    xc, tops = interface_heights(snap, dx, heavy=0, x_range=(0.0, L_TANK))
    if tops.size < 5:
        return math.nan, math.nan, math.nan
    basis = np.stack([np.cos(k * np.pi * xc / L_TANK) for k in range(4)], axis=1)
    coef, *_ = np.linalg.lstsq(basis, tops, rcond=None)
    resid = tops - basis @ coef
    return float(coef[1]), float(np.sqrt(np.mean(resid**2))), float(tops.max() - tops.min())


def late_amplitude(series: dict, window: float) -> float:
    """Largest |mode-1 amplitude| over the last ``window`` seconds, over its initial value."""
    t, amp = np.array(series["t"]), np.abs(np.array(series["amp"], float))
    if not amp.size or not amp[0] > 0:
        return math.nan
    late = t >= t[-1] - window
    return float(np.nanmax(amp[late]) / amp[0])


def run_case(case: dict) -> dict:
    import sph_taichi  # noqa: F401
    from sph_taichi.config import load_scene
    from sph_taichi.params import derive
    from sph_taichi.scene.build import build_particles
    from sph_taichi.simulation import Simulation

    t0 = time.perf_counter()
    rec = dict(case)
    try:
        scene = load_scene(CONFIG, overrides(case))
        params = derive(scene)
        particles = build_particles(scene, params)
        if case["jitter_dx"] > 0:
            fluid = particles.kind == 0
            rng = np.random.default_rng(12345)
            particles.x[fluid] += rng.uniform(-1, 1, size=(int(fluid.sum()), params.dim)) * case["jitter_dx"] * params.dx
        sim = Simulation(scene, params, particles)
    except Exception as exc:  # noqa: BLE001  (a failed set-up is a result too)
        rec.update(status="error", message=f"{type(exc).__name__}: {exc}"[:300], process_s=time.perf_counter() - t0)
        return rec
    g = np.array(params.gravity, float)
    rho_w, rho_a = params.phases[0].rho0, params.phases[1].rho0
    e_wave = 0.25 * (rho_w - rho_a) * float(np.linalg.norm(g)) * AMPLITUDE**2 * L_TANK
    masses = np.array([p.mass for p in params.phases])
    series = {"t": [], "E": [], "amp": [], "rough": [], "spread": [], "speed": [], "rho_w": []}

    def observe(s, snap):
        fluid = snap["kind"] == 0
        x = snap["x"][fluid].astype(np.float64)
        v = snap["v"][fluid].astype(np.float64)
        ph = snap["phase"][fluid].astype(np.int64)
        m = masses[ph]
        series["t"].append(s.t)
        series["E"].append(float(np.sum(0.5 * m * np.einsum("ij,ij->i", v, v)) - np.sum(m * (x @ g))))
        amp, rough, spread = interface_fit(snap, s.params.dx)
        series["amp"].append(amp)
        series["rough"].append(rough / s.params.dx)
        series["spread"].append(spread / s.params.dx)
        series["speed"].append(float(np.sqrt(np.einsum("ij,ij->i", v, v).max())) / s.params.c0)
        series["rho_w"].append(float(np.mean(snap["rho"][fluid][ph == 0])) / rho_w)

    summary = sim.run(progress=False, observers=(observe,))
    final = sim.diagnostics(sim.snapshot(), 0.0)
    m0 = sim.initial
    mass_drift = max(abs(final[f"mass_{p.name}"] - m0[f"mass_{p.name}"]) / m0[f"mass_{p.name}"]
                     for p in params.phases if m0[f"mass_{p.name}"] > 0)
    E = np.array(series["E"])
    dE = (E - E[0]) / e_wave
    rec.update(status=summary["status"], t_reached=summary["t"], message=summary.get("message", "")[:300],
               particles=summary["n_particles"], steps=summary["steps"], loop_s=summary["loop_s"],
               mass_drift=mass_drift, energy_drift_ew=float(dE[-1]), energy_min_ew=float(dE.min()),
               energy_max_ew=float(dE.max()),
               amplitude_ratio=late_amplitude(series, PERIOD),
               roughness_dx=series["rough"][-1], max_roughness_dx=float(np.nanmax(series["rough"])),
               spread_dx=series["spread"][-1], max_speed_c0=float(max(series["speed"])),
               water_density_drift=series["rho_w"][-1] - series["rho_w"][0],
               peak_rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
               process_s=time.perf_counter() - t0)
    return rec


def cases(args) -> list[dict]:
    quick = args.quick
    dx = args.dx or (0.02 if quick else 0.01)
    long_t = args.t_end or (2.0 if quick else 20.0)
    short_t = min(long_t, 0.5 if quick else 2.0)
    base = {"dx": dx, "precision": "f32", "cfl": 0.2, "c0_factor": 10.0, "jitter_dx": 0.0, "interval": 0.05}
    out = []

    def add(name, group, t_end, **kw):
        out.append({**base, "name": name, "group": group, "t_end": t_end, **kw})

    add("slosh f32", "slosh", long_t)
    add("slosh f64", "slosh", long_t, precision="f64")
    for cfl in ((0.4, 0.7, 1.0) if quick else (0.3, 0.4, 0.6, 0.8, 1.0)):
        add(f"cfl {cfl:g}", "cfl", short_t, cfl=cfl)
    for f in ((5.0, 20.0) if quick else (5.0, 7.5, 15.0, 20.0)):
        add(f"c0 factor {f:g}", "c0", short_t, c0_factor=f)
    for j in ((0.1, 0.25) if quick else (0.05, 0.1, 0.2, 0.3)):
        add(f"jitter {j:g} dx", "jitter", short_t, jitter_dx=j)
    add("reference (short)", "reference", short_t)
    if args.only:
        out = [c for c in out if c["group"] in args.only]
    return out[: args.limit] if args.limit else out


def fmt(v, f=".3g") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, f)


def report(rows, meta) -> str:
    from _common import markdown_table

    lines = [(f"Command: `{meta['command']}` ({'quick' if meta['quick'] else 'full'}, {len(rows)} runs, "
             f"{meta['elapsed_s'] / 60:.1f} min, {meta['jobs']} at a time, one Taichi thread each, on {meta['machine']}, "
             f"load average {meta['load']:.2f} at the start; {meta['date']})."), "",
             (f"Two-layer tank (`configs/two_layer.yaml`, water 1000 under air 1 kg/m^3, numerics as shipped unless "
             f"listed) with the water surface at y = {DEPTH} + {AMPLITUDE} cos(pi x / {L_TANK}), sloshing freely. "
             "Energy drift: (E(t) - E(0)) / E_w, E = kinetic + potential energy of all fluid particles, E_w = "
             f"(rho_w - rho_a) g a^2 L / 4 the wave's energy; viscosity, artificial viscosity (0.02) and delta-SPH "
             "dissipate it, so a negative drift is expected and |drift| <= 1 while the wave lasts; a drift above "
             "zero is energy made by the scheme. Amplitude: largest mode-1 cosine coefficient of the interface "
             f"heights over the last {PERIOD:g} s (one wave period) over its initial value. Roughness: RMS of the heights about a 4-term cosine fit, in dx (lattice "
             "noise and mixing). Mass: particle counts per phase times their mass (exact unless particles are "
             "deleted)."), ""]
    headers = ["run", "dx", "prec", "CFL", "c0 factor", "jitter", "t_end", "status (time to failure)", "steps",
               "loop [s]", "mass drift", "energy drift / E_w (min, max)", "amplitude", "roughness / dx (max)",
               "spread / dx", "max |v| / c0", "mean rho_w / rho0 drift"]
    body = []
    for r in rows:
        ok = r.get("status") == "ok"
        status = "ok" if ok else f"{r.get('status')} at t = {fmt(r.get('t_reached'))} s: {r.get('message', '')[:70]}"
        body.append([r["name"], f"{r['dx']:g}", r["precision"], f"{r['cfl']:g}", f"{r['c0_factor']:g}",
                     f"{r['jitter_dx']:g} dx", f"{r['t_end']:g}", status, str(r.get("steps", "-")),
                     fmt(r.get("loop_s"), ".1f"), fmt(r.get("mass_drift"), ".2g"),
                     (f"{fmt(r.get('energy_drift_ew'), '+.3f')} ({fmt(r.get('energy_min_ew'), '+.3f')}, "
                     f"{fmt(r.get('energy_max_ew'), '+.3f')})"),
                     fmt(r.get("amplitude_ratio"), ".3f"),
                     f"{fmt(r.get('roughness_dx'), '.2f')} ({fmt(r.get('max_roughness_dx'), '.2f')})",
                     fmt(r.get("spread_dx"), ".2f"), fmt(r.get("max_speed_c0"), ".3f"),
                     fmt(r.get("water_density_drift"), "+.2e")])
    lines += [markdown_table(headers, body), ""]
    bad = [r for r in rows if r.get("status") != "ok"]
    if bad:
        lines.append("Runs that stopped: " + "; ".join(f"{r['name']} at t = {fmt(r.get('t_reached'))} s"
                                                       for r in bad) + ".")
    else:
        lines.append("Every run reached its end time.")
    f32 = next((r for r in rows if r["name"] == "slosh f32"), None)
    f64 = next((r for r in rows if r["name"] == "slosh f64"), None)
    if f32 and f64 and f32.get("status") == f64.get("status") == "ok":
        lines.append(f"f32 against f64 over {f32['t_end']:g} s: energy drift {fmt(f32['energy_drift_ew'], '+.4f')} "
                     f"and {fmt(f64['energy_drift_ew'], '+.4f')} E_w, amplitude {fmt(f32['amplitude_ratio'], '.4f')} "
                     f"and {fmt(f64['amplitude_ratio'], '.4f')}, loop {fmt(f32['loop_s'], '.1f')} s and "
                     f"{fmt(f64['loop_s'], '.1f')} s.")
    lines += ["", f"Raw data: `{meta['csv']}`."]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="dx = 0.02, 2 s of sloshing, short sweeps")
    ap.add_argument("--t-end", type=float, default=None, help="sloshing time [s] (default 20; quick 2); sweeps "
                    "run min(t_end, 2 s) (quick 0.5 s)")
    from _common import positive
    ap.add_argument("--dx", type=positive(float), default=None, help="particle spacing [m] (default 0.01; quick 0.02)")
    ap.add_argument("--only", nargs="+", choices=("slosh", "cfl", "c0", "jitter", "reference"), default=None)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--limit", type=positive(int), default=None, help="run only the first N runs (smoke tests)")
    from _common import out_folder
    ap.add_argument("--out", type=out_folder, default=ROOT / "docs", help="folder of stability.md and the CSV")
    args = ap.parse_args(argv)
    todo = cases(args)
    started, load = time.perf_counter(), os.getloadavg()[0]
    print(f"{len(todo)} runs, {args.jobs} at a time", flush=True)
    rows = []
    with mp.get_context("spawn").Pool(args.jobs, maxtasksperchild=1) as pool:
        for k, rec in enumerate(pool.imap(run_case, todo), 1):
            rows.append(rec)
            print(f"[{k}/{len(todo)}] {rec['name']:18s} {rec['status']:8s} t={fmt(rec.get('t_reached'))} "
                  f"energy drift {fmt(rec.get('energy_drift_ew'), '+.3f')} E_w ({rec['process_s']:.0f} s)", flush=True)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    stem = "stress_quick" if args.quick else "stress"
    with open(out / f"{stem}.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    import taichi as ti

    meta = {"command": " ".join(["python", "scripts/stress.py", *(sys.argv[1:] if argv is None else argv)]),
            "quick": args.quick, "elapsed_s": time.perf_counter() - started, "jobs": args.jobs, "load": load,
            "machine": f"{os.cpu_count()} cores, {platform.processor() or platform.machine()}, Taichi "
                       f"{'.'.join(map(str, ti.__version__))}",
            "date": datetime.date.today().isoformat(), "csv": f"{stem}.csv"}
    text = report(rows, meta)
    from sph_taichi.analysis import write_doc_section

    path = write_doc_section(out / "stability.md", stem, text,
                             intro="# Stability\n\nMeasured by the scripts named in each section.\n")
    print(text)
    print(f"wrote {out / (stem + '.csv')} and {path} (section {stem}, {meta['elapsed_s'] / 60:.1f} min)", flush=True)
    return 0


if __name__ == "__main__":
    from _common import run_main

    raise SystemExit(run_main(main))

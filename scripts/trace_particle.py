"""Replay a run that went unstable and trace the particle the guard named, step by step.

    python scripts/trace_particle.py configs/dam_break.yaml --set numerics.cfl=0.7 --out $TMPDIR/trace
    python scripts/trace_particle.py CONFIG --id 10394 --until-step 5109 --steps 200 --out DIR

The first pass runs the config (no run folder) to its end or until the guard stops it; the guard names the
particle and the step. The second pass runs the same config again from the start and records, for the last
--steps steps up to that one, the particle's density, position, velocity, acceleration and density rate,
its neighbours within 2h (of its phase, of other phases, wall), the nearest of them, the range of the
densities of those of its phase and the size of the group of its phase linked to it by pairs within 2h (a
drop, or the bulk: 500 or more; periodic images are not followed). A run is
deterministic on one machine and thread count, so the second pass must fail at the same step; the script
says so if it does not. With --id and --until-step the first pass is skipped (and the particle can be one
that never failed).

Writes trace.csv and trace.png into --out and prints the reading of the oscillation that grew at the end:
its period in steps (from the sign changes of the density about its smoothed value over the last --window
steps) and its growth per step (from the envelope). With numerics.integrator verlet it also gives the
omega dt at which the linear analysis' filtered leapfrog (with the run's filter and damping, without its
numerics.verlet_steps) lets a sound wave grow as fast, and that mode's period (scripts/integrator_stability.py,
damping zeta = 0.02). With --doc NAME the reading, the last steps
and the figure go into section NAME of docs/stability.md.

Exit codes: 0 traced, 1 the run stayed stable (nothing to trace without --id), 2 bad input.
"""
from __future__ import annotations

import argparse
import shutil
import sys
import textwrap
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

from _common import machine, markdown_table, plt  # noqa: E402

from sph_taichi.analysis import write_doc_section  # noqa: E402
from sph_taichi.config import ConfigError, load_scene  # noqa: E402
from sph_taichi.output.logs import CsvLog  # noqa: E402
from sph_taichi.simulation import Simulation  # noqa: E402
from sph_taichi.state import FLUID, REMOVED, WALL  # noqa: E402

DOC = ROOT / "docs" / "stability.md"
ZETA = 0.02  # the analysis table's damping
PERIOD_MATCH = 0.15  # how far (relative) a measured period may be from the analysis mode's to be read as it


def parse(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("config", type=Path)
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                    help="config override, as for the CLI (repeatable)")
    ap.add_argument("--id", type=int, default=None, help="the particle id to trace (default: the guard's)")
    ap.add_argument("--until-step", type=int, default=None, help="with --id: the last step to trace")
    ap.add_argument("--steps", type=int, default=120, help="how many steps up to the last one to record")
    ap.add_argument("--window", type=int, default=40, help="steps at the end that the reading takes")
    from _common import out_folder
    ap.add_argument("--out", type=out_folder, default=Path("trace"), help="folder for trace.csv and trace.png")
    ap.add_argument("--doc", default=None, metavar="NAME", help="write section NAME of docs/stability.md")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    if (args.id is None) != (args.until_step is None):
        ap.error("--id and --until-step go together")
    if args.steps < 2 or args.window < 8:
        ap.error("--steps must be at least 2 and --window at least 8")
    return args


CLUSTER_CAP = 500


def cluster_size(x: np.ndarray, member: np.ndarray, i: int, reach: float, cap: int = CLUSTER_CAP) -> int:
    """How many of the particles that ``member`` marks (the traced particle's phase) are linked to particle i
    by chains of pairs closer than ``reach`` (i included): a drop's size; ``cap`` stands for that many or more
    (the bulk). Periodic images are not followed."""
    from scipy.spatial import cKDTree

    pool = np.flatnonzero(member | (np.arange(len(x)) == i))
    tree = cKDTree(x[pool])
    start = int(np.flatnonzero(pool == i)[0])
    seen = np.zeros(len(pool), bool)
    seen[start] = True
    front = [start]
    while front and seen.sum() < cap:
        near = np.unique(np.concatenate([np.asarray(n, int) for n in tree.query_ball_point(tree.data[front],
                                                                                           reach)]))
        new = near[~seen[near]]
        seen[new] = True
        front = list(new)
    return int(min(seen.sum(), cap))


def _record(sim: Simulation, pid: int) -> dict | None:
    """The traced particle's state now, or None once it is gone (deleted, or marked for deletion)."""
    sv = sim.solver
    st = sv.state
    n = st.n[None]
    ids = st.id.to_numpy()[:n]
    kind = st.kind.to_numpy()[:n]
    hit = np.nonzero((ids == pid) & (kind != REMOVED))[0]
    if hit.size == 0:
        return None
    i = int(hit[0])
    x = st.x.to_numpy()[:n]
    rho_all = st.rho.to_numpy()[:n]
    phases = st.phase.to_numpy()[:n].astype(int)
    rho0s = np.array([ph.rho0 for ph in sim.params.phases])
    k = int(phases[i])
    r = np.linalg.norm(x - x[i], axis=1)
    near = (r < 2.0 * sim.params.h) & (np.arange(n) != i)
    same = (kind == FLUID) & (phases == k)
    fluid = near & same
    a = st.a[i].to_numpy()  # one particle's values: read alone, not the whole field
    drho = float(st.drho[i])
    if st.a_d is not None:  # numerics.verlet_damping lagged: the walk sums the damping apart
        a = a + st.a_d[i].to_numpy()
    if st.drho_d is not None:
        drho += float(st.drho_d[i])
    rel = rho_all[fluid] / rho0s[k]
    row = {"step": sim.steps, "t": sim.t, "dt": sim.dt, "rho_over_rho0": float(rho_all[i]) / rho0s[k]}
    for ax, c in enumerate("xyz"[:sv.dim]):
        row[c] = float(x[i, ax])
    row.update({"speed": float(np.linalg.norm(st.v[i].to_numpy())), "accel": float(np.linalg.norm(a)),
                "drho": drho, "fluid_neighbours": int(fluid.sum()),
                "other_phase_neighbours": int((near & (kind == FLUID) & (phases != k)).sum()),
                "wall_neighbours": int((near & (kind == WALL)).sum()),
                "cluster": cluster_size(x, same, i, 2.0 * sim.params.h),
                "nearest_over_dx": float(r[near].min() / sim.params.dx) if near.any() else float("nan"),
                "neighbour_rho_min": float(rel.min()) if rel.size else float("nan"),
                "neighbour_rho_max": float(rel.max()) if rel.size else float("nan")})
    return row


def replay(scene, pid: int, first: int, last: int) -> tuple[list[dict], dict, object]:
    """Run the scene from the start, recording particle ``pid`` after each step from ``first`` to ``last``
    (through the stages of a scene that has them: each stage's solver is traced)."""
    sim = Simulation(scene)
    rows: list[dict] = []

    def trace(solver):
        step = solver.step

        def traced(dt):
            try:
                step(dt)
            finally:
                if first <= sim.steps <= last:
                    got = _record(sim, pid)
                    if got is not None:
                        rows.append(got)
            if sim.steps >= last:
                raise KeyboardInterrupt  # the run loop's clean stop; the summary says "interrupted"
        solver.step = traced

    switch = sim.switch_stage

    def switch_and_trace():
        switch()
        trace(sim.solver)

    trace(sim.solver)
    sim.switch_stage = switch_and_trace
    summary = sim.run(None, progress=False)
    return rows, summary, sim.params


def period_and_growth(values: np.ndarray) -> tuple[float, float]:
    """The oscillation about the smoothed series: its period in steps and its growth per step.

    The smoothing (weights 1 2 2 2 1 over 8) passes a steady or slow series and removes oscillations
    of period 4 and 2 steps entirely, so what is left is the fast part. The period comes from its sign
    changes (interpolated between the steps; two per period), the growth from a least-squares line through
    the log of its envelope (the largest value over each run of one period)."""
    y = np.asarray(values, float)
    if y.size < 8:
        return float("nan"), float("nan")
    smooth = np.convolve(y, np.array([1, 2, 2, 2, 1]) / 8.0, mode="valid")
    dev = y[2:-2] - smooth
    k = np.nonzero(dev[:-1] * dev[1:] < 0)[0]
    if k.size < 2:
        return float("nan"), float("nan")
    at = k + dev[k] / (dev[k] - dev[k + 1])  # the sign changes, interpolated between the steps
    period = 2.0 * (at[-1] - at[0]) / (k.size - 1)
    span = max(int(round(period)), 1)
    env = np.array([np.abs(dev[k:k + span]).max() for k in range(0, dev.size - span + 1)])
    env = np.maximum(env, 1e-300)
    slope = np.polyfit(np.arange(env.size), np.log(env), 1)[0]
    return period, float(np.exp(slope))


def leapfrog_omega_dt(growth: float, nu: float, lagged: bool = False) -> tuple[float, float]:
    """The omega dt beyond the filtered leapfrog's limit (with the lagged damping where ``lagged``) at which
    a sound wave grows by ``growth`` per step, and the period in steps of that mode (nan where the growth
    is not above 1)."""
    from integrator_stability import leapfrog_filter

    def mode(y):
        ev = np.linalg.eigvals(leapfrog_filter(y, ZETA, nu, lagged))
        k = int(np.argmax(np.abs(ev)))
        return float(np.abs(ev[k])), float(np.abs(np.angle(ev[k])))

    if not growth > 1.0:
        return float("nan"), float("nan")
    ys = np.arange(0.0, 2.0, 0.0005)
    g = np.array([mode(y)[0] for y in ys])
    above = np.nonzero(g >= growth)[0]
    if above.size == 0:
        return float("nan"), float("nan")
    y = float(ys[above[0]])
    angle = mode(y)[1]
    return y, (2.0 * np.pi / angle if angle > 0 else float("inf"))


def _count(n: int) -> str:
    return f"{n} or more" if n >= CLUSTER_CAP else str(n)


def _span(rows: list[dict], key: str, fmt=str) -> str:
    """A column's value at the last step and its range over the trace."""
    return (f"{fmt(rows[-1][key])} at the end ({fmt(min(r[key] for r in rows))} to "
            f"{fmt(max(r[key] for r in rows))} over the trace)")


def figure(path: Path, rows: list[dict], pid: int, title: str) -> None:
    steps = np.array([r["step"] for r in rows])
    fig, axes = plt.subplots(3, 1, figsize=(7.5, 7.5), sharex=True)
    ax = axes[0]
    ax.plot(steps, [r["rho_over_rho0"] for r in rows], "k.-", lw=1, ms=3, label=f"particle {pid}")
    ax.fill_between(steps, [r["neighbour_rho_min"] for r in rows], [r["neighbour_rho_max"] for r in rows],
                    color="tab:blue", alpha=0.25, label="its fluid neighbours (range)")
    ax.set_ylabel("rho / rho0")
    ax.legend(fontsize=8)
    ax.set_title("\n".join(textwrap.wrap(title, 95)), fontsize=8)
    ax = axes[1]
    ax.semilogy(steps, [max(r["accel"], 1e-12) for r in rows], "r.-", lw=1, ms=3)
    ax.set_ylabel("|a| [m/s^2]")
    ax = axes[2]
    ax.plot(steps, [r["fluid_neighbours"] for r in rows], "b-", label="fluid neighbours within 2h")
    ax.plot(steps, [r["wall_neighbours"] for r in rows], "g-", label="wall neighbours within 2h")
    ax.set_ylabel("count")
    ax.set_xlabel("step")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv=None) -> int:
    args = parse(argv)
    started = time.perf_counter()
    say = (lambda *a: None) if args.quiet else (lambda *a: print(*a, flush=True))
    try:
        scene = load_scene(args.config, args.sets)
    except ConfigError as exc:
        print(f"{args.config}: {exc}", file=sys.stderr)
        return 2
    guard = None
    if args.id is None:
        say(f"first pass: {args.config} to its end or to the guard ...")
        summary = Simulation(scene).run(None, progress=False)
        if summary["status"] != "unstable":
            print(f"{args.config}: the run ended '{summary['status']}' at t = {summary['t']:.6g} s without the "
                  "guard; nothing to trace (give --id and --until-step to trace a particle anyway)")
            return 1
        guard = summary["message"]
        pid, last = int(summary["unstable"]["id"]), int(summary["unstable"]["step"])
        say(guard)
    else:
        pid, last = args.id, args.until_step
    first = max(last - args.steps + 1, 1)
    say(f"second pass: particle {pid}, steps {first} to {last} ...")
    rows, summary, prm = replay(scene, pid, first, last)
    if not rows:
        why = (f"the run ended '{summary['status']}' at step {summary['steps']}" if summary["steps"] < first
               else f"particle {pid} was not there (or was deleted)")
        print(f"nothing to trace in steps {first} to {last}: {why}", file=sys.stderr)
        return 2
    status = summary["status"]
    if guard is not None:
        same = (status == "unstable" and summary["unstable"]["step"] == last
                and summary["unstable"]["id"] == pid)
        replayed = ("the second pass stopped at the same step on the same particle" if same else
                    f"the second pass did not repeat the first (it ended '{status}': {summary['message']})")
    else:
        replayed = f"the second pass ended '{status}' at step {summary['steps']}"
    rho = np.array([r["rho_over_rho0"] for r in rows])
    window = rho[-args.window:]
    period, growth = period_and_growth(window)
    reading = [f"- Traced: particle {pid}, steps {rows[0]['step']} to {rows[-1]['step']} "
               f"(t = {rows[0]['t']:.6g} to {rows[-1]['t']:.6g} s); {replayed}.",
               (f"- Over its last {window.size} steps its density oscillates about its smoothed value with a "
                f"period of {period:.2f} steps and grows by {growth:.3f} per step." if np.isfinite(growth) else
                f"- No oscillation could be measured over its last {window.size} steps (fewer than 8, or no "
                "sign change about the smoothed density)."),
               f"- Its neighbours within 2h: {_span(rows, 'fluid_neighbours')} of its phase, "
               f"{_span(rows, 'other_phase_neighbours')} of others, {_span(rows, 'wall_neighbours')} wall; the "
               f"particles of its phase linked to it by pairs within 2h: {_span(rows, 'cluster', _count)}."]
    if prm.integrator == "verlet" and np.isfinite(growth):
        lagged = prm.verlet_damping == "lagged"
        y, p = leapfrog_omega_dt(growth, prm.verlet_filter, lagged)
        if np.isfinite(y):
            reading.append(f"- Under the filtered leapfrog (nu = {prm.verlet_filter:g}, zeta = {ZETA:g}"
                           + (", the lagged damping" if lagged else "") + ") a sound "
                           f"wave grows that fast at omega dt = {y:.3f}, with a period of {p:.2f} steps "
                           "(scripts/integrator_stability.py)"
                           + ("." if abs(period - p) <= PERIOD_MATCH * p else
                              f"; the measured period, {period:.2f} steps, is not that mode's, so the growth is "
                              "likely something else (such as the leapfrog's odd-even mode, period 2)."))
        else:
            reading.append("- No growth beyond the filtered leapfrog's limit was measured.")
    args.out.mkdir(parents=True, exist_ok=True)
    log = CsvLog(args.out / "trace.csv", list(rows[0]))
    for r in rows:
        log.write(r)
    log.close()
    title = f"{args.config.name} {' '.join(args.sets)}: particle {pid}"
    figure(args.out / "trace.png", rows, pid, title)
    print("\n".join(reading))
    print(f"wrote {args.out / 'trace.csv'} and {args.out / 'trace.png'}")
    if args.doc:
        image = DOC.parent / "images" / f"trace_{args.doc}.png"
        image.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(args.out / "trace.png", image)
        tail = rows[-16:]
        table = markdown_table(
            ["step", "t [s]", "dt [s]", "rho/rho0", "|v| [m/s]", "|a| [m/s^2]", "fluid / wall neighbours", "group",
             "nearest [dx]", "neighbours' rho/rho0"],
            [[str(r["step"]), f"{r['t']:.6f}", f"{r['dt']:.3e}", f"{r['rho_over_rho0']:.4f}", f"{r['speed']:.2f}",
              f"{r['accel']:.3g}", f"{r['fluid_neighbours']} / {r['wall_neighbours']}", _count(r["cluster"]),
              f"{r['nearest_over_dx']:.2f}", f"{r['neighbour_rho_min']:.3f} to {r['neighbour_rho_max']:.3f}"]
             for r in tail])
        given = list(argv if argv is not None else sys.argv[1:])
        if "--out" in given[:-1]:  # a scratch folder is named as such, not by this machine's path
            k = given.index("--out") + 1
            if not Path(given[k]).resolve().is_relative_to(ROOT):
                given[k] = f"$TMPDIR/{Path(given[k]).name}"
        cmd = " ".join(["python scripts/trace_particle.py", *given])
        text = (f"## Trace of a particle before the guard: {args.doc}\n\n"
                f"Command: `{cmd}` ({time.strftime('%Y-%m-%d')}, {(time.perf_counter() - started) / 60:.1f} min; "
                f"{machine()}).\n" + ("" if guard is None else f"The guard: {guard}\n") + "\n"
                + "\n".join(reading) + f"\n\nThe last {len(tail)} steps:\n\n{table}\n\n"
                f"![trace](images/trace_{args.doc}.png)\n")
        write_doc_section(DOC, f"trace_{args.doc}", text, "# Stability\n")
        print(f"updated {DOC} (section trace_{args.doc})")
    return 0


if __name__ == "__main__":
    from _common import run_main

    raise SystemExit(run_main(main))

"""The dam-break matrix from several perturbed starts: each option set's error with its spread.

    python scripts/benchmark_repeats.py                            # a/dx 40 73, 3 starts, every set
    python scripts/benchmark_repeats.py --res 10 --repeats 2 --kernels cubic_spline --out /tmp/r

The matrix of scripts/benchmark.py runs each option set once from the lattice. Its dam-break front
depends on the splash, which is chaotic: f32 and f64 of the same set differ by up to a quarter of a
point of error_ref at a/dx = 73, as much as the sets differ from each other. Here every set runs
--repeats times at each a/dx: start 0 from the lattice as in the matrix, the others with every water
particle moved by a uniform random offset of up to --jitter dx per axis (seed = the start's number).
The runs are the matrix's own (scripts/benchmark.py run_one: t_end = 0.3 s, one Taichi thread, a
process each), --jobs at a time, so the sets share the machine alike.

For each set: the mean and the sample standard deviation over the starts of error_ref (against the
converged front of docs/dam_break_reference.json), of the Martin and Moyce error (best time shift) and
of the run time. The shipped set counts as dominated by another set when that set is no worse in both
mean run time (within benchmark.TIE) and mean error_ref (not above it by more than twice the standard
error of the difference of the means), and clearly better in one: time below by more than TIE, or
error_ref below by more than twice that standard error.

Writes the `repeats` section of docs/benchmarks.md, docs/benchmark_repeats.json and
docs/images/benchmark_repeats.png.
"""
from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(ROOT))

import benchmark  # noqa: E402

NAME = "repeats"


def specs(resolutions, repeats: int, jitter: float, momenta, kernels, precisions) -> list[dict]:
    """The matrix's dam-break runs at ``resolutions``, each set ``repeats`` times (start 0 from the lattice)."""
    base = [s for s in benchmark.plan(["dam_break"], False, ["cpu"])
            if s["res"] in resolutions and (not momenta or s["momentum"] in momenta)
            and (not kernels or s["kernel"] in kernels) and (not precisions or s["precision"] in precisions)]
    return [{**s, "seed": k, "jitter": jitter if k else 0.0} for s in base for k in range(repeats)]


def set_key(r: dict) -> tuple:
    return (r["res"], r["momentum"], r["kernel"], r["precision"])


def mean_sd(values) -> tuple[float, float, int]:
    """Mean and sample standard deviation of the finite values (sd nan for fewer than 2), and their count."""
    v = np.array([x for x in values if isinstance(x, float) and math.isfinite(x)])
    if v.size == 0:
        return math.nan, math.nan, 0
    return float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else math.nan, int(v.size)


def summarise(rows: list[dict]) -> list[dict]:
    """One record per (a/dx, set): the starts' mean and standard deviation of each error and the run time."""
    groups: dict = {}
    for r in rows:
        groups.setdefault(set_key(r), []).append(r)
    out = []
    for key, runs in sorted(groups.items()):
        ok = [r for r in runs if r.get("status") == "ok"]
        rec = {"res": key[0], "momentum": key[1], "kernel": key[2], "precision": key[3], "arch": runs[0]["arch"],
               "default": bool(runs[0]["default"]), "starts": len(runs), "ok": len(ok)}
        for name in ("error_ref", "error", "run_s"):
            m, sd, n = mean_sd([r.get(name) for r in ok])
            rec[name], rec[name + "_sd"], rec[name + "_n"] = m, sd, n
        lattice = [r for r in ok if r["seed"] == 0]
        rec["error_ref_lattice"] = lattice[0]["error_ref"] if lattice else math.nan
        out.append(rec)
    return out


def difference_se(a: dict, b: dict, key: str = "error_ref") -> float:
    """Standard error of the difference of two sets' mean ``key`` (nan if either has fewer than 2 starts)."""
    terms = [s[key + "_sd"] ** 2 / s[key + "_n"] for s in (a, b)]
    return math.sqrt(sum(terms)) if all(math.isfinite(t) for t in terms) else math.nan


def dominates(o: dict, s: dict, key: str = "error_ref") -> bool:
    """Set o dominates set s: no worse in mean run time (within TIE) and mean error ``key`` (within twice
    the standard error of their difference), and clearly better in one of the two."""
    if o is s or not all(math.isfinite(x) for x in (o[key], s[key], o["run_s"], s["run_s"])):
        return False
    se = difference_se(o, s, key)
    if not math.isfinite(se):
        return False
    no_worse = o["run_s"] <= s["run_s"] * (1 + benchmark.TIE) and o[key] <= s[key] + 2 * se
    better = o["run_s"] < s["run_s"] * (1 - benchmark.TIE) or o[key] < s[key] - 2 * se
    return no_worse and better


ERRORS = {"error_ref": "error_ref", "error": "the Martin and Moyce error"}


def verdicts(sets: list[dict], key: str = "error_ref") -> list[str]:
    """Per a/dx: whether the shipped set is dominated in run time and error ``key``, and by which sets."""
    name = ERRORS[key]
    lines = []
    for res in sorted({s["res"] for s in sets}):
        here = [s for s in sets if s["res"] == res]
        ship = [s for s in here if s["default"]]
        if not ship:
            lines.append(f"- a/dx = {res:g}: the shipped set was not among the runs.")
            continue
        s = ship[0]
        by = [o for o in here if dominates(o, s, key)]
        best = min((o for o in here if math.isfinite(o[key])), key=lambda o: o[key], default=None)
        head = (f"- a/dx = {res:g}: the shipped set {benchmark.label(s)} has {name} {100 * s[key]:.2f} "
                f"+- {100 * s[key + '_sd']:.2f} % in {s['run_s']:.1f} s")
        if by:
            lines.append(head + "; dominated by " + "; ".join(
                f"{benchmark.label(o)} ({100 * o[key]:.2f} +- {100 * o[key + '_sd']:.2f} % in {o['run_s']:.1f} s)"
                for o in by) + ".")
        else:
            lines.append(head + "; no set dominates it" + (
                f" (lowest mean: {benchmark.label(best)}, {100 * best[key]:.2f} % in {best['run_s']:.1f} s)"
                if best is not None and best is not s else " (the lowest mean of all sets)") + ".")
    return lines


def table(sets: list[dict]) -> str:
    from _common import markdown_table

    def pm(r, key, scale=100.0, f=".2f"):
        m, sd = r[key], r[key + "_sd"]
        if not math.isfinite(m):
            return "-"
        return f"{scale * m:{f}} +- {scale * sd:{f}}" if math.isfinite(sd) else f"{scale * m:{f}}"

    return markdown_table(
        ["a/dx", "set", "starts ok", "error_ref [%]", "error_ref, lattice start [%]",
         "Martin and Moyce, best shift [%]", "run [s]"],
        [[f"{r['res']:g}", benchmark.label(r) + (" (shipped)" if r["default"] else ""), f"{r['ok']} / {r['starts']}",
          pm(r, "error_ref"),
          f"{100 * r['error_ref_lattice']:.2f}" if math.isfinite(r["error_ref_lattice"]) else "-",
          pm(r, "error"), pm(r, "run_s", 1.0, ".1f")] for r in sets])


def figure(sets: list[dict], out: Path) -> str:
    from _common import plt, save_benchmark_figure

    resolutions = sorted({s["res"] for s in sets})
    fig, axes = plt.subplots(1, len(resolutions), figsize=(5.5 * len(resolutions), 4.2), squeeze=False)
    for ax, res in zip(axes[0], resolutions):
        for s in (s for s in sets if s["res"] == res and math.isfinite(s["error_ref"])):
            style = dict(marker="o" if s["kernel"] == "cubic_spline" else "s",
                         color="C3" if s["default"] else ("C0" if s["precision"] == "f32" else "C2"))
            ax.errorbar(s["run_s"], 100 * s["error_ref"], xerr=s["run_s_sd"] if math.isfinite(s["run_s_sd"]) else None,
                        yerr=100 * s["error_ref_sd"] if math.isfinite(s["error_ref_sd"]) else None,
                        capsize=2, ls="none", **style)
            ax.annotate(benchmark.label(s), (s["run_s"], 100 * s["error_ref"]), fontsize=6, xytext=(3, 2),
                        textcoords="offset points")
        ax.set_xlabel("run time, mean over the starts [s]")
        ax.set_ylabel("error_ref, mean +- sd [%]")
        ax.set_title(f"a/dx = {res:g} (red: shipped; blue f32, green f64)")
    fig.tight_layout()
    return save_benchmark_figure(fig, out, NAME)


def report(out: Path, rows: list[dict], meta: dict) -> str:
    """The section from the runs and the run's own record (command, date, load, time, jobs, starts, jitter);
    writes the figure into ``out``/images."""
    ref = benchmark.load_reference(out)
    sets = summarise(rows)
    image = figure(sets, out)
    where = (f"the reference front of `{benchmark.REF_FILE}` (a/dx = {ref['res']:g}, made with "
             f"{benchmark.walls_text(ref)})") if ref is not None else "no reference front (error_ref is nan)"
    verdict = "\n\n".join("\n".join(verdicts(sets, key)) for key in ERRORS)
    return f"""## The dam-break matrix from several starts: each set's error with its spread

Command: `{meta['command']}`
({meta['date']}, {meta['machine']}, load average {meta['load_start']:.1f} at the start and
{meta['load_end']:.1f} at the end, {meta['elapsed_s']:.0f} s in all, {meta['jobs']} run(s) at a time).
The matrix's dam break (`configs/dam_break.yaml`, t_end = 0.3 s, one Taichi thread, a process per run),
each option set {meta['repeats']} times: start 0 from the lattice as in the matrix, the others with every water
particle moved by up to {meta['jitter_dx']:g} dx per axis (uniform, seed = the start's number). error_ref against
{where}. Mean +- sample standard deviation over the starts; run: the time loop after its first
output interval (as in the matrix).

{table(sets)}

Is the shipped set dominated? (no worse in mean run time within {100 * benchmark.TIE:g} % and in the mean
error within twice the standard error of the difference, and clearly better in one of them; first for
error_ref, then for the Martin and Moyce error)

{verdict}

![error_ref against run time with the spread of the starts]({image})
"""


def main(argv=None) -> int:
    import json

    from _common import load_average, save_benchmark, short_machine

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--res", type=float, nargs="+", default=[40, 73], help="a/dx (among the matrix's)")
    ap.add_argument("--repeats", type=int, default=3, help="starts per set: the lattice and repeats - 1 perturbed")
    ap.add_argument("--jitter", type=float, default=0.01, help="largest offset of a perturbed start per axis [dx]")
    ap.add_argument("--jobs", type=int, default=2, help="runs at a time (one Taichi thread each)")
    ap.add_argument("--momenta", nargs="+", choices=benchmark.MOMENTA, default=None)
    ap.add_argument("--kernels", nargs="+", choices=benchmark.KERNELS, default=None)
    ap.add_argument("--precisions", nargs="+", choices=benchmark.PRECISIONS, default=None)
    from _common import out_folder
    ap.add_argument("--out", type=out_folder, default=ROOT / "docs", help="folder of benchmarks.md and the JSON")
    ap.add_argument("--report-only", action="store_true",
                    help="rewrite the section and the figure from the JSON of an earlier run in --out")
    args = ap.parse_args(argv)
    out = Path(args.out)
    if args.report_only:
        path = out / f"benchmark_{NAME}.json"
        if not path.is_file():
            print(f"benchmark_repeats.py: --report-only needs {path}, which does not exist", file=sys.stderr)
            return 2
        data = json.loads(path.read_text())["results"]
        text = report(out, data["runs"], data["meta"])
        save_benchmark(out, NAME, data["meta"]["machine"], {**data, "sets": summarise(data["runs"])}, text)
        return 0
    if args.repeats < 2:
        print(f"benchmark_repeats.py: --repeats must be at least 2 for a spread, got {args.repeats}", file=sys.stderr)
        return 2
    if not 0 < args.jitter <= 0.25:
        print(f"benchmark_repeats.py: --jitter must be in (0, 0.25] dx, got {args.jitter}", file=sys.stderr)
        return 2
    if args.jobs < 1:
        print(f"benchmark_repeats.py: --jobs must be at least 1, got {args.jobs}", file=sys.stderr)
        return 2
    todo = specs(args.res, args.repeats, args.jitter, args.momenta, args.kernels, args.precisions)
    if not todo:
        print(f"benchmark_repeats.py: the matrix's dam break has no run at --res {args.res} with these options "
              f"(its a/dx: {list(benchmark.CASES['dam_break']['full'])})", file=sys.stderr)
        return 2
    ref = benchmark.load_reference(out)
    started = time.time()
    load_start = load_average()
    with mp.get_context("spawn").Pool(args.jobs, maxtasksperchild=1) as pool:
        rows = benchmark.run_fronts(
            pool, todo, ref, lambda rec: f"a/dx = {rec['res']:g}, {benchmark.label(rec)}, start {rec['seed']}: "
            f"{rec['status']}, {rec.get('run_s', 0):.1f} s, error {benchmark.fmt(rec['error'])}, "
            f"error_ref {benchmark.fmt(rec['error_ref'])}")
    for r in rows:  # the front histories are long: the JSON keeps what the tables show
        r.pop("front_T", None)
        r.pop("front_Z", None)
    meta = {"command": "python scripts/benchmark_repeats.py " + " ".join(argv if argv is not None else sys.argv[1:]),
            "date": time.strftime("%Y-%m-%d %H:%M"), "machine": short_machine(), "load_start": load_start,
            "load_end": load_average(), "elapsed_s": time.time() - started, "jobs": args.jobs,
            "repeats": args.repeats, "jitter_dx": args.jitter}
    text = report(out, rows, meta)
    save_benchmark(out, NAME, short_machine(), {"runs": rows, "sets": summarise(rows), "meta": meta}, text)
    return 0


if __name__ == "__main__":
    from _common import run_main

    raise SystemExit(run_main(main))

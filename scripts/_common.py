"""What the validation scripts share: paths, the run loop, the machine line, tables, figures."""
from __future__ import annotations

import argparse
import contextlib
import datetime
import os
import platform
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:  # validate this checkout, whatever is installed
    sys.path.insert(0, str(ROOT))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402,F401

from sph_taichi.analysis import ReferenceDataMissing, write_doc_section  # noqa: E402


def _missing_data_hook(kind, exc, tb, default=sys.excepthook):
    """A script whose reference table is missing says where it looked and exits 2, without a traceback."""
    if isinstance(exc, ReferenceDataMissing):
        print(f"{Path(sys.argv[0]).name}: {exc}", file=sys.stderr)
        sys.exit(2)
    default(kind, exc, tb)


sys.excepthook = _missing_data_hook
from sph_taichi.config import load_scene  # noqa: E402
from sph_taichi.simulation import Simulation  # noqa: E402

CONFIGS = ROOT / "configs"
DOC = ROOT / "docs" / "validation.md"
IMAGES = ROOT / "docs" / "images"
SECTIONS = ("dam_break", "hydrostatic", "poiseuille", "couette", "lid_driven_cavity")

INTRO = """# Validation

Full-resolution comparisons of the solver with published data and analytic solutions. Each
section below is written by its script (`scripts/validate_<name>.py`) from the runs it makes,
and is replaced when that script runs again; the small versions that CI runs are in
`tests/test_validation.py`. The reference tables are in `../shared/data/` (see its README for
how each one is compared).

""" + "\n".join(f"<!-- {name}:begin -->\n<!-- {name}:end -->\n" for name in SECTIONS)


def number_list(kind, low=None):
    """An argparse type for a comma-separated list of ``kind`` (int or float), each at least ``low``: the text
    itself, checked, so that a bad value is a usage error (exit 2) and not a traceback later."""
    def check(text: str) -> str:
        try:
            values = [kind(v) for v in text.split(",")]
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected comma-separated {kind.__name__} values, got {text!r}") from None
        if low is not None and any(v < low for v in values):
            raise argparse.ArgumentTypeError(f"every value must be at least {low}, got {text!r}")
        return text
    return check


def positive(kind, zero: bool = False):
    """An argparse type for one ``kind`` (int or float) above 0 (at least 0 with ``zero``): a count or a size
    that is not is a usage error (exit 2), not runs that fail one after the other."""
    def check(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {'an' if kind is int else 'a'} {kind.__name__}, "
                                             f"got {text!r}") from None
        if not (value >= 0 if zero else value > 0):
            raise argparse.ArgumentTypeError(f"must be {'at least 0' if zero else 'above 0'}, got {text!r}")
        return value
    check.__name__ = kind.__name__
    return check


def out_folder(text: str) -> Path:
    """argparse type of an output folder: a path that is a file is a usage error at the start (exit 2), not a
    traceback after the runs."""
    if not str(text).strip():
        raise argparse.ArgumentTypeError(f"an empty folder name (got {text!r})")
    if Path(text).exists() and not Path(text).is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a file, not a folder")
    return Path(text)


def out_file(text: str) -> Path:
    """argparse type of a file to write (a document): a path that is a folder, or under a file, is a usage error."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a folder, not a file")
    if any(p.exists() and not p.is_dir() for p in path.parents):
        raise argparse.ArgumentTypeError(f"{text}: a folder above it is a file")
    return path


def doc_options(ap: argparse.ArgumentParser) -> None:
    """--no-doc, --doc and --images: where a validation script writes its section and its figures."""
    ap.add_argument("--no-doc", action="store_true", help="print the table, write neither docs nor images")
    ap.add_argument("--doc", type=out_file, default=DOC, help="markdown file to update (default: docs/validation.md)")
    ap.add_argument("--images", type=out_folder, default=IMAGES,
                    help="folder for the PNG figures (default: docs/images)")


def parser(description: str) -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--arch", default=None, help="Taichi backend (runtime.arch; default: the config's)")
    ap.add_argument("--threads", type=int, default=None, help="CPU threads (runtime.threads)")
    doc_options(ap)
    ap.add_argument("--quiet", action="store_true", help="print only the final table")
    return ap


def images_link(args) -> str:
    """The doc's link to its images folder: 'images' as shipped, else the path from --doc's folder to --images."""
    try:
        return Path(os.path.relpath(Path(args.images).resolve(), Path(args.doc).resolve().parent)).as_posix()
    except ValueError:  # another drive
        return Path(args.images).resolve().as_posix()


@contextlib.contextmanager
def figures_folder(args):
    """The folder a script draws its figures into: --images, or with --no-doc a temporary one removed after."""
    if args.no_doc:
        with tempfile.TemporaryDirectory(prefix="figures_") as tmp:
            yield Path(tmp)
    else:
        Path(args.images).mkdir(parents=True, exist_ok=True)
        yield Path(args.images)


def runtime_overrides(args) -> list[str]:
    out = []
    if args.arch:
        out.append(f"runtime.arch={args.arch}")
    if args.threads:
        out.append(f"runtime.threads={args.threads}")
    return out


def log(args, *text):
    if not args.quiet:
        print(*text, flush=True)


def run(config: str, overrides: list[str], observe) -> tuple[dict, Simulation]:
    """One run of a shipped config with overrides, no run folder; ``observe(sim, snap)`` at
    every output time. Returns the run summary (with the resolved dx) and the simulation."""
    scene = load_scene(CONFIGS / config, overrides)
    sim = Simulation(scene)
    summary = sim.run(progress=False, observers=(observe,))
    summary["dx"] = sim.params.dx
    summary["h"] = sim.params.h
    summary["c0"] = sim.params.c0
    return summary, sim


def parse_variants(ap, items, start: dict[str, list[str]] | None = None) -> dict[str, list[str]]:
    """--variant items LABEL=KEY=VALUE as {label: [overrides]}, after ``start``: a label given more than once
    collects all its overrides, LABEL= adds a run with none; anything else is an argument error."""
    out = {k: list(v) for k, v in (start or {}).items()}
    for item in items:
        label, sep, override = item.partition("=")
        if not sep or not label or (override and "=" not in override):
            ap.error(f"--variant {item!r}: give LABEL=KEY=VALUE or LABEL=")
        out.setdefault(label, []).extend([override] if override else [])
    return out


def sliding_speed(scene, config: str) -> float:
    """The x speed of the one solid of a shipped scene that slides (solids[].velocity); exits naming the config
    if it has none or several."""
    sliding = [s for s in scene.solids if s.velocity is not None and any(s.velocity)]
    if len(sliding) != 1:
        raise SystemExit(f"configs/{config}: expected one sliding solid, found {len(sliding)}")
    return sliding[0].velocity[0]


def run_columns(summary: dict) -> list[str]:
    """Cost columns of a run, in table order: particles, steps, wall s, particle-steps/s."""
    return [str(summary["n_particles"]), str(summary["steps"]), f"{summary['loop_s']:.0f}",
            f"{summary['particle_steps_per_s'] / 1e6:.2f} M"]


RUN_HEADERS = ["particles", "steps", "wall [s]", "particle-steps/s"]


def cpu_name() -> str:
    """The processor's model name (from /proc/cpuinfo where there is one)."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return cpu


def machine() -> str:
    cpu = cpu_name()
    import taichi as ti

    from sph_taichi.runtime import _current

    arch = _current["arch"] if _current else "?"
    version = ".".join(map(str, ti.__version__))
    return (f"{cpu}, {os.cpu_count()} cores visible, {platform.system()} {platform.release()}; "
            f"Python {platform.python_version()}, Taichi {version} ({arch} backend)")


def command() -> str:
    script = Path(sys.argv[0]).resolve()
    try:
        script = script.relative_to(ROOT)
    except ValueError:
        pass
    return " ".join(["python", str(script), *map(shlex.quote, sys.argv[1:])])


def span(values, fmt: str = "{:.1f}", sep: str = " to ") -> str:
    """``lo to hi`` of the formatted values, or the single value when they agree."""
    lo, hi = fmt.format(min(values)), fmt.format(max(values))
    return lo if lo == hi else f"{lo}{sep}{hi}"


def listing(values, fmt: str) -> str:
    """The values formatted with ``fmt`` and joined by commas."""
    return ", ".join(format(v, fmt) for v in values)


def markdown_table(headers: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def header(title: str, started: float) -> str:
    took = time.perf_counter() - started
    return (f"## {title}\n\n"
            f"Produced by `{command()}` on {datetime.date.today().isoformat()} "
            f"({took / 60:.1f} min in all).\nMachine: {machine()}.\n")


def save_benchmark_figure(fig, out, name: str) -> str:
    """Save ``fig`` as <out>/images/benchmark_<name>.png (110 dpi) and close it; return the link from benchmarks.md."""
    images = Path(out) / "images"
    images.mkdir(parents=True, exist_ok=True)
    fig.savefig(images / f"benchmark_{name}.png", dpi=110)
    plt.close(fig)
    return f"images/benchmark_{name}.png"


def _quick_keeps_docs(args) -> bool:
    """--quick with the default --doc or the default --images: a trial run, which must not replace the full study
    that docs/validation.md and docs/images hold, neither its text nor its figures (give both --doc and --images
    to write a quick one elsewhere)."""
    return bool(getattr(args, "quick", False)) and (Path(args.doc).resolve() == DOC.resolve()
                                                    or Path(args.images).resolve() == IMAGES.resolve())


def save_figure(fig, args, name: str) -> str:
    """Save under the images folder at 100 dpi; return the link relative to the doc
    (nothing is saved with --no-doc, or with --quick into the shipped docs)."""
    if args.no_doc or _quick_keeps_docs(args):
        plt.close(fig)
        return ""
    args.images.mkdir(parents=True, exist_ok=True)
    path = args.images / name
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)
    try:
        return os.path.relpath(path, args.doc.resolve().parent)
    except ValueError:
        return str(path)


def publish(args, name: str, text: str, table: str):
    print(table, flush=True)
    if args.no_doc:
        return
    if _quick_keeps_docs(args):
        print(f"--quick: {args.doc} (section {name}) and its figures keep the full study; give --doc FILE and "
              f"--images DIR to write this quick one", flush=True)
        return
    path = write_doc_section(args.doc, name, text, intro=INTRO)
    print(f"updated {path} (section {name})", flush=True)


def jitter_fluid(solver, amount: float, seed: int = 0) -> None:
    """Move every fluid particle off its lattice by a uniform random offset of up to amount dx per
    axis (fixed seed), then recompute the state the first kick needs: for timing, the same particles
    in the state of a developed flow; with a small amount, a perturbed start of the same scene."""
    import numpy as np

    state = solver.state
    x = state.x.to_numpy()
    live = np.flatnonzero(state.kind.to_numpy()[: state.n_active] == 0)
    rng = np.random.default_rng(seed)
    x[live] += rng.uniform(-amount, amount, size=(live.size, x.shape[1])) * solver.params.dx
    state.x.from_numpy(x)
    solver.initialise()


# ---------------------------------------------------------------- the timing benchmarks' plumbing
BENCH_INTRO = "# Benchmarks\n\nAccuracy against cost, measured by the scripts named in each section.\n"


def child_result(cmd: list[str]):
    """Run a benchmark child process that prints its result as one ``RESULT <json>`` line;
    return (the decoded result or None, the child's stderr)."""
    import json
    import subprocess

    proc = subprocess.run(cmd, capture_output=True, text=True)
    line = next((s for s in proc.stdout.splitlines() if s.startswith("RESULT ")), None)
    return (json.loads(line[len("RESULT "):]) if line is not None else None), proc.stderr


def short_machine() -> str:
    return f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"


def load_average() -> float:
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")


def save_benchmark(out, name: str, machine: str, results, text: str) -> None:
    """docs/benchmark_<name>.json (date, machine, results) and section ``name`` of benchmarks.md
    in the folder ``out``; prints the section."""
    import json

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"benchmark_{name}.json").write_text(json.dumps(
        {"date": time.strftime("%Y-%m-%d %H:%M"), "machine": machine, "results": results}, indent=2))
    write_doc_section(out / "benchmarks.md", name, text, BENCH_INTRO)
    print(text)


def time_two_modes(key: str | dict, modes: tuple[str, str], dx: float, threads: int, steps: int, rounds: int,
                   jitter: float):
    """Inside a benchmark child: the default dam break at spacing ``dx`` built once per value of the
    config key ``key`` (``modes``), or with the overrides ``key[mode]`` where ``key`` maps each mode to
    a list of them, the fluid jittered, 5 warm-up steps; then the simulations take turns, one block of
    ``steps`` steps each per round. Returns (the simulations, ms per step of every block per mode)."""
    import sph_taichi  # noqa: F401
    from sph_taichi.config import load_scene
    from sph_taichi.simulation import Simulation

    root = Path(__file__).resolve().parent.parent
    sims = {}
    for mode in modes:
        scene = load_scene(root / "configs" / "dam_break.yaml",
                           [f"numerics.dx={dx}", "output.frames=false", f"runtime.threads={threads}",
                            *(key[mode] if isinstance(key, dict) else [f"{key}={mode}"])])
        sim = Simulation(scene)
        if jitter > 0:
            jitter_fluid(sim.solver, jitter)
        for _ in range(5):
            sim.solver.step(sim.solver.next_dt()[0])
        sims[mode] = sim
    ms = {mode: [] for mode in modes}
    for _ in range(rounds):
        for mode in modes:
            solver = sims[mode].solver
            t0 = time.perf_counter()
            for _ in range(steps):
                solver.step(solver.next_dt()[0])
            ms[mode].append((time.perf_counter() - t0) / steps * 1e3)
    return sims, ms


def two_mode_main(argv, doc: str, script: str, one, report):
    """The command line shared by the two-mode benchmarks (light passes, pair walk): in a child
    (--child), print ``RESULT`` with ``one(sizes, threads, steps, rounds, jitter)`` and return None;
    otherwise run the children and return (args, results, start time)."""
    import argparse
    import json

    root = Path(script).resolve().parent.parent
    ap = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    ap.add_argument("--sizes", default="0.002,0.0007725,0.0003883", type=number_list(float, 1e-9),
                    help="particle spacings of the dam break (default: ~14k, ~80k, ~300k particles)")
    ap.add_argument("--threads", default="1,2", type=number_list(int, 1), help="thread counts, one child process each")
    ap.add_argument("--steps", type=positive(int, zero=True), default=0,
                    help="steps per timed block (0: about 0.25 s of work)")
    ap.add_argument("--rounds", type=positive(int), default=9, help="timed blocks per mode, the two modes taking turns")
    ap.add_argument("--jitter", type=float, default=0.25, help="random offset of the fluid, in dx (0: lattice)")
    ap.add_argument("--out", type=out_folder, default=root / "docs", help="folder of benchmarks.md and the JSON")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    sizes = [float(s) for s in args.sizes.split(",")]
    if args.child is not None:
        print("RESULT " + json.dumps(one(sizes, int(args.threads), args.steps, args.rounds, args.jitter)))
        return None
    started = time.time()
    results = two_mode_children(script, sizes, [int(t) for t in args.threads.split(",")], args.steps,
                                args.rounds, args.jitter, report)
    return args, results, started


def two_mode_children(script: str, sizes: list[float], threads_list: list[int], steps: int, rounds: int,
                      jitter: float, report):
    """The parent side: one child process of ``script`` per thread count and spacing, each timing
    blocks of about 0.25 s (or ``steps`` steps); ``report(result)`` prints a line per result.
    Returns the results (a failed child leaves an entry with its error)."""
    import sys

    results = []
    for threads in threads_list:
        for dx in sizes:
            n_steps = steps or max(3, int(round(0.25 * 2.5e6 / (14198 * (0.002 / dx) ** 2))))
            cmd = [sys.executable, script, "--child", "1", "--sizes", str(dx), "--threads", str(threads),
                   "--steps", str(n_steps), "--rounds", str(rounds), "--jitter", str(jitter)]
            got_all, stderr = child_result(cmd)
            if got_all is None:
                print(f"{threads} threads, dx = {dx}: failed\n{stderr[-2000:]}", file=sys.stderr)
                results.append({"threads": threads, "dx": dx, "steps": n_steps, "error": stderr[-300:]})
                continue
            for got in got_all:
                got.update(threads=threads, steps=n_steps)
                results.append(got)
                report(got)
    return results


def checkout_commit(root: Path) -> str:
    """The checkout's commit, with + when its tracked files differ from it."""
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              cwd=root, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                               text=True, cwd=root).stdout.strip()
        return head + ("+" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "?"


def check_scene(config, sets=()) -> None:
    """A ConfigError (exit 2 through run_main, naming the file or the key) for a config that does not load with
    these overrides: checked before a script starts the child processes or runs that would each fail on it."""
    from sph_taichi.config import load_scene

    load_scene(config, list(sets))


def run_main(main) -> int:
    """A script's exit code from ``main()``: a ConfigError (a missing config, an unknown key in --set) is the
    package's one line per problem and exit 2, as on its command line, not a traceback."""
    from sph_taichi.config.loader import ConfigError

    try:
        return main()
    except ConfigError as exc:
        for line in exc.problems:
            print(line, file=sys.stderr)
        return 2

"""The gathering walks testing each candidate or collecting the neighbours first
(runtime.candidate_tests), timed side by side.

    python scripts/benchmark_candidate_tests.py              # 14k, 80k, 300k particles; 1 and 2 threads
    python scripts/benchmark_candidate_tests.py --sizes 0.004 --threads 2 --steps 5 --rounds 3

About three in eight of the candidates in the cells around a particle are its neighbours. "branch"
tests each and jumps over the pair terms of the others; off the lattice the outcome is random and
the processor mispredicts a good share of the jumps. "compact" first collects a row's neighbours
into a small buffer without a jump, then runs the pair terms over it (sph_taichi.neighbors,
``for_each_neighbor_compacted``); the continuity walk and the wall extrapolation gather, and so
does the momentum walk where it cannot take each pair once. The default dam break at each spacing,
the fluid jittered by --jitter dx, is stepped in both modes in one process, the two simulations
taking turns block by block; whole steps are timed. The two give the same particles bit for bit
with runtime.fast_math off (tests/test_neighbors.py). Writes the `candidate_tests` section of
docs/benchmarks.md and docs/benchmark_candidate_tests.json. Run it on an idle machine.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from _common import load_average, save_benchmark, short_machine, two_mode_main  # noqa: E402

MODES = ("branch", "compact")


def one(sizes: list[float], threads: int, steps: int, rounds: int, jitter: float) -> list[dict]:
    """Inside a child process (one thread count): per spacing, the two modes take turns."""
    import numpy as np

    from _common import time_two_modes

    out = []
    for dx in sizes:
        sims, ms = time_two_modes("runtime.candidate_tests", MODES, dx, threads, steps, rounds, jitter)
        assert sims["compact"].solver.compact and not sims["branch"].solver.compact
        out.append({"dx": dx, "particles": sims["branch"].solver.state.n_active, "ms": ms,
                    "ms_median": {m: float(np.median(v)) for m, v in ms.items()}})
        del sims
    return out


def report(got):
    m = got["ms_median"]
    print(f"{got['threads']} thread(s), {got['particles']:>9,} particles: branch {m['branch']:8.2f} ms, "
          f"compact {m['compact']:8.2f} ms per step", flush=True)


def main(argv=None) -> int:
    got = two_mode_main(argv, __doc__, __file__, one, report)
    if got is None:  # a child: its RESULT is printed
        return 0
    args, results, started = got
    rows = ["| threads | particles | branch [ms per step] | compact [ms per step] | compact / branch | "
            "M particle-steps/s, branch | M particle-steps/s, compact |", "|---|---|---|---|---|---|---|"]
    for r in results:
        if "error" in r:
            rows.append(f"| {r['threads']} | dx = {r['dx']:g} m | failed | - | - | - | - |")
            continue
        b, c = r["ms_median"]["branch"], r["ms_median"]["compact"]
        rows.append(f"| {r['threads']} | {r['particles']:,} | {b:.2f} | {c:.2f} | {c / b:.2f} | "
                    f"{r['particles'] / b / 1e3:.2f} | {r['particles'] / c / 1e3:.2f} |")
    machine, load = short_machine(), load_average()
    text = f"""## The gathering walks: a test per candidate or the neighbours collected first (runtime.candidate_tests)

Command: `python scripts/benchmark_candidate_tests.py {' '.join(argv if argv is not None else sys.argv[1:])}`
({time.strftime('%Y-%m-%d %H:%M')}, {machine}, load average {load:.1f} at the end, {time.time() - started:.0f} s
in all). `configs/dam_break.yaml` at each spacing, the fluid jittered by up to {args.jitter:g} dx, f32,
the momentum walk taking each pair once (the CPU default), light passes as auto picks them; median of
{args.rounds} blocks of whole steps per mode after 5 warm-up steps, the two simulations taking turns block
by block in one process per thread count and size. Particle-steps count every particle, walls included.

{chr(10).join(rows)}
"""
    save_benchmark(args.out, "candidate_tests", machine, results, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

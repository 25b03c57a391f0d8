"""The particles' vector fields in either memory layout (runtime.field_layout), timed side by side.

    python scripts/benchmark_field_layout.py              # 14k, 80k, 300k particles; 1 and 2 threads
    python scripts/benchmark_field_layout.py --sizes 0.004 --threads 2 --steps 5 --rounds 3

A Taichi vector field is stored either with the components of one particle side by side (aos) or
with each component in an array of its own (soa). The neighbour walks read the position and the
velocity of every candidate neighbour; the arithmetic is the same in both layouts, only the loads
differ. The default dam break at each spacing, the fluid jittered by --jitter dx (positions only),
is stepped in both layouts in one process, the two simulations taking turns block by block; whole
steps are timed. Writes the `field_layout` section of docs/benchmarks.md and
docs/benchmark_field_layout.json. Run it on an idle machine: the numbers are wall-clock.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from _common import load_average, save_benchmark, short_machine, two_mode_main  # noqa: E402

MODES = ("aos", "soa")


def one(sizes: list[float], threads: int, steps: int, rounds: int, jitter: float) -> list[dict]:
    """Inside a child process (one thread count): per spacing, the two layouts take turns."""
    import numpy as np

    from _common import time_two_modes

    out = []
    for dx in sizes:
        sims, ms = time_two_modes("runtime.field_layout", MODES, dx, threads, steps, rounds, jitter)
        for mode in MODES:
            assert sims[mode].solver.state.layout == mode
        a, b = (sims[m].solver.state for m in MODES)
        n = a.n_active
        # the same arithmetic in both layouts: after the same steps the flows agree
        dev = float(np.abs(a.x.to_numpy()[:n] - b.x.to_numpy()[:n]).max()) if n == b.n_active else float("nan")
        out.append({"dx": dx, "particles": n, "ms": ms, "max_position_difference_m": dev,
                    "ms_median": {m: float(np.median(v)) for m, v in ms.items()}})
        del sims
    return out


def report(got):
    m = got["ms_median"]
    print(f"{got['threads']} thread(s), {got['particles']:>9,} particles: aos {m['aos']:8.2f} ms, "
          f"soa {m['soa']:8.2f} ms per step", flush=True)


def main(argv=None) -> int:
    got = two_mode_main(argv, __doc__, __file__, one, report)
    if got is None:  # a child: its RESULT is printed
        return 0
    args, results, started = got
    rows = ["| threads | particles | aos [ms per step] | soa [ms per step] | soa / aos | "
            "M particle-steps/s, aos | M particle-steps/s, soa | largest position difference |",
            "|---|---|---|---|---|---|---|---|"]
    for r in results:
        if "error" in r:
            rows.append(f"| {r['threads']} | dx = {r['dx']:g} m | failed | - | - | - | - | - |")
            continue
        a, s = r["ms_median"]["aos"], r["ms_median"]["soa"]
        rows.append(f"| {r['threads']} | {r['particles']:,} | {a:.2f} | {s:.2f} | {s / a:.2f} | "
                    f"{r['particles'] / a / 1e3:.2f} | {r['particles'] / s / 1e3:.2f} | "
                    f"{r['max_position_difference_m']:.1e} m |")
    machine, load = short_machine(), load_average()
    text = f"""## Vector fields: components side by side or apart (runtime.field_layout)

Command: `python scripts/benchmark_field_layout.py {' '.join(argv if argv is not None else sys.argv[1:])}`
({time.strftime('%Y-%m-%d %H:%M')}, {machine}, load average {load:.1f} at the end, {time.time() - started:.0f} s
in all). `configs/dam_break.yaml` at each spacing, the fluid jittered by up to {args.jitter:g} dx, f32;
median of {args.rounds} blocks per layout after 5 warm-up steps, the two simulations taking turns block
by block in one process per thread count and size. Particle-steps count every particle, walls
included. The last column compares the positions of the two simulations after all their steps
(fast math on: the compiler may order the arithmetic differently in the two builds).

{chr(10).join(rows)}
"""
    save_benchmark(args.out, "field_layout", machine, results, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Link cells split along the row axis (numerics.link_cell_row_split), timed side by side.

    python scripts/benchmark_row_split.py              # 14k, 80k, 300k particles; 1 and 2 threads
    python scripts/benchmark_row_split.py --splits 1,4 --sizes 0.004 --threads 2 --steps 5 --rounds 3

A walk takes the link cells of a row (along the first axis that is not periodic) as one range of
particles. With cells as wide as the support plus the skin (w = 2h + 0.3h), a row of the gather walk
spans 3w and holds the candidates of an area 3w x 3w, of which a disc of radius 2h (about 28 %) lies
within the support. Cells m times narrower along the row keep the three rows and shorten each to
(2 + 1/m) w, so the walk tests (2 + 1/m) / 3 of the candidates: 0.83 for m = 2, 0.75 for m = 4, for
m times as many cells to count, sum and keep. The pair-once walk's half stencil shrinks likewise.
The default dam break at each spacing, the fluid jittered by --jitter dx (positions only), as in a
developed flow, is stepped with each split in one process, the simulations taking turns block by
block; whole steps are timed, so the number is what a run gains. Writes the `row_split` section of
docs/benchmarks.md and docs/benchmark_row_split.json. Run it on an idle machine: the numbers are
wall-clock.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from _common import load_average, save_benchmark, short_machine, two_mode_main  # noqa: E402

SPLITS = ("1", "2", "4")


def one(sizes: list[float], threads: int, steps: int, rounds: int, jitter: float) -> list[dict]:
    """Inside a child process (one thread count): per spacing, the splits take turns."""
    import numpy as np

    from _common import time_two_modes

    out = []
    for dx in sizes:
        sims, ms = time_two_modes("numerics.link_cell_row_split", SPLITS, dx, threads, steps, rounds, jitter)
        for m in SPLITS:
            assert sims[m].solver.cells.row_split == int(m)
        solver = sims[SPLITS[0]].solver
        out.append({"dx": dx, "particles": solver.state.n_active, "ms": ms,
                    "ms_median": {m: float(np.median(v)) for m, v in ms.items()},
                    "cells": {m: int(sims[m].solver.grid_spec.total) for m in SPLITS},
                    "field_bytes_per_particle": solver.state.nbytes_per_particle()})
        del sims
    return out


def report(got):
    m = got["ms_median"]
    print(f"{got['threads']} thread(s), {got['particles']:>9,} particles: "
          + ", ".join(f"split {k} {v:8.2f} ms" for k, v in m.items()), flush=True)


def main(argv=None) -> int:
    got = two_mode_main(argv, __doc__, __file__, one, report)
    if got is None:  # a child: its RESULT is printed
        return 0
    args, results, started = got
    base = SPLITS[0]
    head = ["threads", "particles", *[f"split {m} [ms per step]" for m in SPLITS],
            *[f"split {m} / split {base}" for m in SPLITS[1:]], *[f"M particle-steps/s, split {m}" for m in SPLITS],
            "cells, split " + " / ".join(SPLITS)]
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in results:
        if "error" in r:
            rows.append(f"| {r['threads']} | dx = {r['dx']:g} m | failed |" + " - |" * (len(head) - 3))
            continue
        t = r["ms_median"]
        cells = " / ".join(f"{r['cells'][m]:,}" for m in SPLITS)
        rows.append(f"| {r['threads']} | {r['particles']:,} | " + " | ".join(f"{t[m]:.2f}" for m in SPLITS) + " | "
                    + " | ".join(f"{t[m] / t[base]:.3f}" for m in SPLITS[1:]) + " | "
                    + " | ".join(f"{r['particles'] / t[m] / 1e3:.2f}" for m in SPLITS) + f" | {cells} |")
    machine, load = short_machine(), load_average()
    text = f"""## Link cells split along the row axis (numerics.link_cell_row_split)

Command: `python scripts/benchmark_row_split.py {' '.join(argv if argv is not None else sys.argv[1:])}`
({time.strftime('%Y-%m-%d %H:%M')}, {machine}, load average {load:.1f} at the end, {time.time() - started:.0f} s
in all). `configs/dam_break.yaml` at each spacing, the fluid jittered by up to {args.jitter:g} dx, f32,
the walks and light passes as auto picks them; median of {args.rounds} blocks of whole steps per split after
5 warm-up steps, the simulations taking turns block by block in one process per thread count and size.
Particle-steps count every particle, walls included. Split m: the cells m times narrower along x (the
row axis of the closed tank); a gather walk then tests (2 + 1/m) / 3 of the candidates of square cells.

{chr(10).join(rows)}
"""
    save_benchmark(args.out, "row_split", machine, results, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

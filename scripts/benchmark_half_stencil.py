"""What evaluating each pair once would buy: a stand-alone micro-benchmark of two neighbour walks.

    python scripts/benchmark_half_stencil.py                     # 12k and 78k particles, 1 and 2 threads
    python scripts/benchmark_half_stencil.py --sizes 60x50 --threads 1 --repeats 3

Not the solver: a jittered 2D lattice (dx = 1, h = 1.3 dx, cells 2h + 0.3h, the rows of cells
contiguous in memory as in sph_taichi.neighbors) and a pair term shaped like the momentum walk's
(the cubic spline gradient, the paper's pressure term, the Kajtar-Monaghan viscosity and the
artificial viscosity, f32). Two walks compute the same sums:

- full: what the solver does; every particle gathers over the 3 x 3 cells around its own, so each
  pair is evaluated twice, once from each side, and only the particle's own sum is written.
- half: every pair once. A particle meets the later particles of its own cell and the next cell
  of its row, and the three cells of the row above; both particles of the pair are updated. The
  cells are taken in 6 colours (column mod 3, row mod 2), one parallel loop per colour, so that
  no two cells of a loop write the same particle: no atomics.

With uniform density and pressure the pair term is antisymmetric and both walks must give the
same sums, which the script checks. The two walks take turns; a time is the median of --repeats
calls. Writes docs/benchmark_half_stencil.json and the `half_stencil` section of
docs/benchmarks.md. Wall-clock: run it on an idle machine.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def child(threads: int, nx: int, ny: int, repeats: int) -> dict:
    import numpy as np
    import taichi as ti

    ti.init(arch=ti.cpu, cpu_max_num_threads=threads, offline_cache=False)
    dx, h = 1.0, 1.3
    support = 2.0 * h
    cell = support + 0.3 * h
    n = nx * ny
    rng = np.random.default_rng(0)
    xs = np.stack(np.meshgrid(np.arange(nx) + 0.5, np.arange(ny) + 0.5, indexing="ij"), -1).reshape(-1, 2) * dx
    xs += rng.uniform(-0.25, 0.25, xs.shape) * dx
    ncx, ncy = int(np.ceil(nx * dx / cell)) + 1, int(np.ceil(ny * dx / cell)) + 1
    flat = np.clip((xs[:, 0] / cell).astype(int), 0, ncx - 1) + ncx * np.clip((xs[:, 1] / cell).astype(int), 0, ncy - 1)
    order = np.lexsort((np.arange(n), flat))
    xs, flat = xs[order], flat[order]
    starts = np.searchsorted(flat, np.arange(ncx * ncy + 1)).astype(np.int32)

    x = ti.Vector.field(2, ti.f32, n)
    v = ti.Vector.field(2, ti.f32, n)
    rho = ti.field(ti.f32, n)
    p = ti.field(ti.f32, n)
    a_full = ti.Vector.field(2, ti.f32, n)
    a_half = ti.Vector.field(2, ti.f32, n)
    cs = ti.field(ti.i32, ncx * ncy + 1)
    x.from_numpy(xs.astype(np.float32))
    v.from_numpy((0.1 * rng.normal(size=(n, 2))).astype(np.float32))
    rho.from_numpy((1000.0 + rng.normal(size=n)).astype(np.float32))
    p.from_numpy((100.0 * rng.normal(size=n)).astype(np.float32))
    cs.from_numpy(starts)
    s2, inv_h, eta2 = support * support, 1.0 / h, 0.01 * h * h
    alpha_g = 15.0 / (7.0 * np.pi * h * h) / h
    ncx3, ncy2 = (ncx + 2) // 3, (ncy + 1) // 2

    @ti.func
    def pair(i, j, r, r2):
        rl = ti.sqrt(r2)
        q = rl * inv_h
        aa = ti.max(2.0 - q, 0.0)
        bb = ti.max(1.0 - q, 0.0)
        gw = r * (alpha_g * 0.5 * (4.0 * bb * bb - aa * aa) / rl)
        vr = (v[i] - v[j]).dot(r)
        fp = -(1.0 / rho[i]) * (p[i] / rho[i] + p[j] / rho[j])
        visc = (1.0 / rho[i]) * 0.1 * vr / (rho[j] * h * ti.sqrt(r2 + eta2))
        av = 0.2 * h * ti.min(vr, 0.0) / (0.5 * (rho[i] + rho[j]) * (r2 + eta2))
        return (fp + visc + av) * gw

    @ti.kernel
    def full():
        for i in range(n):
            xi = x[i]
            cx = ti.min(ti.max(ti.cast(ti.floor(xi[0] / cell), ti.i32), 0), ncx - 1)
            cy = ti.min(ti.max(ti.cast(ti.floor(xi[1] / cell), ti.i32), 0), ncy - 1)
            acc = ti.Vector.zero(ti.f32, 2)
            for dy in ti.static(range(-1, 2)):
                yy = cy + dy
                if 0 <= yy < ncy:
                    for j in range(cs[ti.max(cx - 1, 0) + ncx * yy], cs[ti.min(cx + 1, ncx - 1) + ncx * yy + 1]):
                        r = xi - x[j]
                        r2 = r.dot(r)
                        if r2 < s2 and r2 > 0.0:
                            acc += pair(i, j, r, r2)
            a_full[i] = acc

    @ti.func
    def pairs_once(i, xi, lo, hi):
        """Pairs of i with the particles lo..hi-1, each once: i's part returned, j's written."""
        acc = ti.Vector.zero(ti.f32, 2)
        for j in range(lo, hi):
            r = xi - x[j]
            r2 = r.dot(r)
            if r2 < s2:
                f = pair(i, j, r, r2)
                acc += f
                a_half[j] = a_half[j] - f * (rho[i] / rho[j])
        return acc

    @ti.func
    def cell_pairs(cx, cy):
        c = cx + ncx * cy
        for i in range(cs[c], cs[c + 1]):
            xi = x[i]
            acc = pairs_once(i, xi, i + 1, cs[ti.min(cx + 1, ncx - 1) + ncx * cy + 1])
            if cy + 1 < ncy:
                up = ncx * (cy + 1)
                acc += pairs_once(i, xi, cs[ti.max(cx - 1, 0) + up], cs[ti.min(cx + 1, ncx - 1) + up + 1])
            a_half[i] = a_half[i] + acc

    @ti.kernel
    def half():
        for i in range(n):
            a_half[i] = ti.Vector.zero(ti.f32, 2)
        for oy in ti.static(range(2)):
            for ox in ti.static(range(3)):
                for k in range(ncx3 * ncy2):
                    cx = 3 * (k % ncx3) + ox
                    cy = 2 * (k // ncx3) + oy
                    if cx < ncx and cy < ncy:
                        cell_pairs(cx, cy)

    walks = {"full": full, "half": half}
    for f in walks.values():
        f()
    ti.sync()
    ms = {k: [] for k in walks}
    for _ in range(repeats):
        for k, f in walks.items():
            t0 = time.perf_counter()
            f()
            ti.sync()
            ms[k].append((time.perf_counter() - t0) * 1e3)
    # the same sums: with uniform density and pressure the pair term is antisymmetric
    rho.fill(1000.0)
    p.fill(50.0)
    full()
    half()
    ti.sync()
    af, ah = a_full.to_numpy(), a_half.to_numpy()
    return {"threads": threads, "particles": n, "ms": ms,
            "ms_median": {k: float(np.median(val)) for k, val in ms.items()},
            "max_difference": float(np.abs(af - ah).max()), "max_sum": float(np.abs(af).max())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="120x100,300x260", help="lattices NXxNY (default ~12k and 78k particles)")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--out", default=str(ROOT / "docs"))
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        t, nx, ny = (int(v) for v in args.child.split(","))
        print("RESULT " + json.dumps(child(t, nx, ny, args.repeats)))
        return 0
    from _common import child_result, load_average, save_benchmark, short_machine

    started = time.time()
    results = []
    for t in (int(v) for v in args.threads.split(",")):
        for size in args.sizes.split(","):
            nx, ny = (int(v) for v in size.split("x"))
            r, stderr = child_result([sys.executable, __file__, "--child", f"{t},{nx},{ny}", "--repeats",
                                      str(args.repeats)])
            if r is None:
                print(f"{t} threads, {size}: failed\n{stderr[-2000:]}", file=sys.stderr)
                return 1
            results.append(r)
            m = r["ms_median"]
            print(f"{t} thread(s), {r['particles']:,} particles: full {m['full']:.2f} ms, half {m['half']:.2f} ms "
                  f"(half / full {m['half'] / m['full']:.2f}); max difference {r['max_difference']:.2e} of "
                  f"{r['max_sum']:.2e}", flush=True)
    rows = ["| threads | particles | full walk [ms] | half walk [ms] | half / full | max difference of the sums |",
            "|---|---|---|---|---|---|"]
    for r in results:
        m = r["ms_median"]
        rows.append(f"| {r['threads']} | {r['particles']:,} | {m['full']:.2f} | {m['half']:.2f} | "
                    f"{m['half'] / m['full']:.2f} | {r['max_difference']:.1e} (of {r['max_sum']:.1e}) |")
    machine, load = short_machine(), load_average()
    text = f"""## Each pair once: a half-stencil walk (stand-alone micro-benchmark)

Command: `python scripts/benchmark_half_stencil.py {' '.join(argv if argv is not None else sys.argv[1:])}`
({time.strftime('%Y-%m-%d %H:%M')}, {machine}, load average {load:.1f} at the end, {time.time() - started:.0f} s
in all). Not the solver: a jittered 2D lattice and a momentum-like pair term (the script's docstring
says what it is). "full" gathers over the 3 x 3 cells, as the solver's walks do; "half" evaluates each
pair once and updates both particles, the cells in 6 colours so that no atomics are needed. Medians of
{args.repeats} calls per walk, the two walks taking turns.

{chr(10).join(rows)}
"""
    save_benchmark(args.out, "half_stencil", machine, results, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

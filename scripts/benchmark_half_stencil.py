"""What evaluating each pair once would buy: a stand-alone micro-benchmark of two neighbour walks.

    python scripts/benchmark_half_stencil.py                     # 12k and 78k particles, 1 and 2 threads
    python scripts/benchmark_half_stencil.py --sizes 60x50 --threads 1 --repeats 3
    python scripts/benchmark_half_stencil.py --lists 0.3   # and the walks over Verlet lists (2h + 0.3h)
    python scripts/benchmark_half_stencil.py --vector      # and the gather walk without a branch, vectorised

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

With --vector the gather walk is also run in forms that the compiler can vectorise across the
candidates of a row (see ``vector_walks``), each with whether the optimised LLVM IR of its kernel holds
8-wide float vectors; the results go to docs/benchmark_vector_walk.json and the `vector_walk` section.

With --lists SKIN the same walks are also run over Verlet lists (the particles within 2h + SKIN h,
made from the cells; see ``list_walks``), with the time to make the lists, and the results go to
docs/benchmark_verlet_list.json and the `verlet_list` section instead.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def child(threads: int, nx: int, ny: int, repeats: int, lists: float | None = None, vector: bool = False) -> dict:
    """The walks on one lattice; with ``lists`` (the list skin in h) also the Verlet-list walks, with
    ``vector`` the vectorisable gather walks."""
    import os
    import shutil
    import tempfile

    import numpy as np
    import taichi as ti

    ir_dir = None
    if vector:  # Taichi writes each compiled module's optimised IR into the working directory
        ir_dir = tempfile.mkdtemp(prefix="vector_walk_ir_")
        os.chdir(ir_dir)
    ti.init(arch=ti.cpu, cpu_max_num_threads=threads, offline_cache=False, print_kernel_llvm_ir_optimized=vector)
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

    @ti.func
    def cell_of(xi):
        cx = ti.min(ti.max(ti.cast(ti.floor(xi[0] / cell), ti.i32), 0), ncx - 1)
        cy = ti.min(ti.max(ti.cast(ti.floor(xi[1] / cell), ti.i32), 0), ncy - 1)
        return cx, cy

    @ti.func
    def row(cx, cy):
        """The particles of the three cells around column cx in row cy: one range."""
        return cs[ti.max(cx - 1, 0) + ncx * cy], cs[ti.min(cx + 1, ncx - 1) + ncx * cy + 1]

    @ti.kernel
    def full():
        for i in range(n):
            xi = x[i]
            cx, cy = cell_of(xi)
            acc = ti.Vector.zero(ti.f32, 2)
            for dy in ti.static(range(-1, 2)):
                yy = cy + dy
                if 0 <= yy < ncy:
                    lo, hi = row(cx, yy)
                    for j in range(lo, hi):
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
            _, own_end = row(cx, cy)
            acc = pairs_once(i, xi, i + 1, own_end)
            if cy + 1 < ncy:
                lo, hi = row(cx, cy + 1)
                acc += pairs_once(i, xi, lo, hi)
            a_half[i] = a_half[i] + acc

    half = colour_kernel(n, ncx, ncy, a_half, cell_pairs)

    walks = {"full": full, "half": half}
    info = {}
    if lists is not None:
        extra, info = list_walks(x, n, cs, ncx, ncy, cell_of, row, (support + lists * h) ** 2, s2, pair,
                                 rho, repeats)
        walks.update(extra)
    if vector:
        extra, info = vector_walks(x, n, cs, ncx, ncy, cell_of, row, s2, pair)
        walks.update(extra)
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
    for f in walks.values():
        f()
    ti.sync()
    af, ah = a_full.to_numpy(), a_half.to_numpy()
    res = {"threads": threads, "particles": n, "ms": ms,
           "ms_median": {k: float(np.median(val)) for k, val in ms.items()},
           "max_difference": float(np.abs(af - ah).max()), "max_sum": float(np.abs(af).max())}
    if vector:
        sums = info.pop("sums")
        res["vector_difference"] = {k: float(np.abs(sums[k].to_numpy() - af).max()) for k in sums}
        res["vectorised"] = ir_vector_widths(ir_dir, list(sums))
        shutil.rmtree(ir_dir, ignore_errors=True)
        info = {}
    if info:
        # a list walk must give its cell walk's sums: the same pairs in the same order
        sums = info.pop("sums")
        res.update(info, list_skin_h=lists, list_difference={
            k: float(np.abs(sums[k].to_numpy() - (af if "full" in k else ah)).max()) for k in sums})
    return res


def colour_kernel(n, ncx, ncy, dst, cell):
    """A kernel that zeroes ``dst`` and calls ``cell(cx, cy)`` for every cell, in 6 colours (column mod 3,
    row mod 2), one parallel loop each: two cells of a loop never write the same particle."""
    import taichi as ti

    ncx3, ncy2 = (ncx + 2) // 3, (ncy + 1) // 2

    @ti.kernel
    def walk():
        for i in range(n):
            dst[i] = ti.Vector.zero(ti.f32, 2)
        for oy in ti.static(range(2)):
            for ox in ti.static(range(3)):
                for k in range(ncx3 * ncy2):
                    cx = 3 * (k % ncx3) + ox
                    cy = 2 * (k // ncx3) + oy
                    if cx < ncx and cy < ncy:
                        cell(cx, cy)
    return walk


CHUNK = 16  # LLVM vectorises a loop of a constant trip count only from 16 iterations up
PAD = 32  # a multiple of the vector loop's step (8 lanes, interleaved by LLVM's choice)
VECTOR_WALKS = ("vector_masked", "vector_padded", "vector_chunks", "vector_one_range")


def vector_walks(x, n, cs, ncx, ncy, cell_of, row, s2, pair):
    """The gather walk in four forms without a branch in the loop body (``--vector``), so that LLVM's
    loop vectoriser can take 8 candidates at a time: the pair term is computed for every candidate and
    multiplied by zero outside the support, for j == i and past the end of the row.

    - masked: the rows' loops as in "full" (a trip count known only at run time).
    - padded: each row's loop run on to a multiple of PAD candidates, the lanes past the row masked, so
      that no candidate is left to the scalar remainder loop that follows the vector loop.
    - chunks: each row in chunks of CHUNK candidates, the inner loop of a constant trip count, the
      last chunk's surplus lanes masked (their index clamped to a particle that exists).
    - one range: the three rows as one run of candidates, a lane's index picked from the row it
      falls in (the loads become gathers), in chunks of CHUNK.
    Returns the walks and their sum fields (``sums``)."""
    import taichi as ti

    out = {k: ti.Vector.field(2, ti.f32, n) for k in VECTOR_WALKS}

    @ti.func
    def lane(i, xi, j, ok):
        """pair() of i and j, or an exact zero where the lane is off (outside the support, j == i, or
        no candidate): a masked lane computes at a safe distance and is dropped."""
        r = xi - x[j]
        r2 = r.dot(r)
        on = ok and r2 < s2 and r2 > 0.0
        return ti.select(on, 1.0, 0.0) * pair(i, j, r, ti.select(on, r2, s2))

    def make(kind):
        dst = out[kind]

        def walk():
            for i in range(n):
                xi = x[i]
                cx, cy = cell_of(xi)
                acc = ti.Vector.zero(ti.f32, 2)
                if ti.static(kind == "vector_one_range"):
                    los = ti.Vector.zero(ti.i32, 3)
                    ends = ti.Vector.zero(ti.i32, 3)  # where each row ends in the run
                    run = 0
                    for d in ti.static(range(3)):
                        yy = cy + d - 1
                        lo, hi = 0, 0
                        if 0 <= yy < ncy:
                            lo, hi = row(cx, yy)
                        los[d] = lo - run
                        run += hi - lo
                        ends[d] = run
                    for c in range((run + CHUNK - 1) // CHUNK):
                        for t in range(CHUNK):
                            u = c * CHUNK + t
                            j = ti.select(u < ends[0], los[0] + u, ti.select(u < ends[1], los[1] + u, los[2] + u))
                            acc += lane(i, xi, ti.min(j, n - 1), u < run)
                else:
                    for dy in ti.static(range(-1, 2)):
                        yy = cy + dy
                        if 0 <= yy < ncy:
                            lo, hi = row(cx, yy)
                            if ti.static(kind == "vector_masked"):
                                for j in range(lo, hi):
                                    acc += lane(i, xi, j, True)
                            elif ti.static(kind == "vector_padded"):
                                for j in range(lo, lo + (hi - lo + PAD - 1) // PAD * PAD):
                                    acc += lane(i, xi, ti.min(j, n - 1), j < hi)
                            else:
                                for c in range((hi - lo + CHUNK - 1) // CHUNK):
                                    for t in range(CHUNK):
                                        j = lo + c * CHUNK + t
                                        acc += lane(i, xi, ti.min(j, n - 1), j < hi)
                dst[i] = acc
        walk.__name__ = kind  # the kernel's name in the IR that ir_vector_widths reads
        return ti.kernel(walk)

    return {k: make(k) for k in out}, {"sums": out}


def ir_vector_widths(ir_dir: str, kernels: list[str]) -> dict:
    """For each kernel, the float vector widths in its optimised LLVM IR and how many values of each
    (one module, one .ll file per compiled kernel)."""
    import re

    found = {k: {} for k in kernels}
    for path in sorted(Path(ir_dir).glob("*.ll")):
        text = path.read_text()
        for k in kernels:
            if re.search(rf"define [^@]*@{k}_c\d+", text):
                for width in re.findall(r"<(\d+) x float>", text):
                    found[k][width] = found[k].get(width, 0) + 1
    return {k: {w: c for w, c in sorted(v.items(), key=lambda kv: int(kv[0]))} for k, v in found.items()}


def list_walks(x, n, cs, ncx, ncy, cell_of, row, rl2, s2, pair, rho, repeats):
    """Verlet lists made from the link cells, and the walks over them (``--lists``).

    A list holds, for every particle, the particles within rl = 2h + skin of it at the time it is
    made (compressed rows: an offset per particle, then the neighbour indices): "full" every such
    particle of the 3 x 3 cells (for a gather walk), "half" only those of the half stencil of the
    pair-once walk (each pair once). The list walks compute the same pair term as the cell walks,
    either testing r < 2h ("test") or not ("no test": the cubic spline's gradient is zero beyond 2h,
    so a pair outside adds an exact zero and the sum is the same). Returns the walks and the
    build times and sizes of the two lists.
    """
    import numpy as np
    import taichi as ti

    per = int(np.ceil(np.pi * rl2 * 1.3)) + 8  # room per particle (dx = 1), checked after the count
    off = {k: ti.field(ti.i32, n + 1) for k in ("full", "half")}
    nbr = {"full": ti.field(ti.i32, n * per), "half": ti.field(ti.i32, n * per // 2 + 8)}
    out = {k: ti.Vector.field(2, ti.f32, n)
           for k in ("list_full", "list_full_nt", "list_half", "list_half_nt", "compact_full", "compact_half")}

    def make_pass(kind, write):
        o, nb = off[kind], nbr[kind]

        @ti.func
        def scan_row(i, xi, lo, hi, c):
            for j in range(lo, hi):
                r = xi - x[j]
                if r.dot(r) < rl2 and j != i:
                    if ti.static(write):
                        nb[o[i] + c] = j
                    c += 1
            return c

        @ti.kernel
        def pass_():
            for i in range(n):
                xi = x[i]
                cx, cy = cell_of(xi)
                c = 0
                if ti.static(kind == "full"):
                    for dy in ti.static(range(-1, 2)):
                        yy = cy + dy
                        if 0 <= yy < ncy:
                            lo, hi = row(cx, yy)
                            c = scan_row(i, xi, lo, hi, c)
                else:
                    _, own_end = row(cx, cy)
                    c = scan_row(i, xi, i + 1, own_end, c)
                    if cy + 1 < ncy:
                        lo, hi = row(cx, cy + 1)
                        c = scan_row(i, xi, lo, hi, c)
                if ti.static(not write):
                    o[i + 1] = c
        return pass_

    def make_scan(o):
        @ti.kernel
        def scan():
            ti.loop_config(serialize=True)
            for _ in range(1):
                o[0] = 0
                for i in range(n):
                    o[i + 1] += o[i]
        return scan

    def builder(kind):
        count, scan, fill = make_pass(kind, False), make_scan(off[kind]), make_pass(kind, True)

        def build():
            count()
            scan()
            fill()
        return build

    builds = {k: builder(k) for k in ("full", "half")}

    def make_full(test):
        dst = out["list_full" if test else "list_full_nt"]
        o, nb = off["full"], nbr["full"]

        @ti.kernel
        def walk():
            for i in range(n):
                xi = x[i]
                acc = ti.Vector.zero(ti.f32, 2)
                for k in range(o[i], o[i + 1]):
                    j = nb[k]
                    r = xi - x[j]
                    r2 = r.dot(r)
                    if ti.static(test):
                        if r2 < s2:
                            acc += pair(i, j, r, r2)
                    else:
                        acc += pair(i, j, r, r2)
                dst[i] = acc
        return walk

    def make_half(test):
        dst = out["list_half" if test else "list_half_nt"]
        o, nb = off["half"], nbr["half"]

        @ti.func
        def one(i, j, xi):
            r = xi - x[j]
            f = pair(i, j, r, r.dot(r))
            dst[j] = dst[j] - f * (rho[i] / rho[j])
            return f

        @ti.func
        def cell(cx, cy):
            c = cx + ncx * cy
            for i in range(cs[c], cs[c + 1]):
                xi = x[i]
                acc = ti.Vector.zero(ti.f32, 2)
                for m in range(o[i], o[i + 1]):
                    j = nb[m]
                    if ti.static(test):
                        r = xi - x[j]
                        if r.dot(r) < s2:
                            acc += one(i, j, xi)
                    else:
                        acc += one(i, j, xi)
                dst[i] = dst[i] + acc
        return colour_kernel(n, ncx, ncy, dst, cell)

    def make_compacted(kind, room):
        """A cell walk in two stages per particle: its candidates within 2h are collected into a
        local buffer without a branch (every candidate is stored, the count advances only for a
        neighbour), then the pair term runs over the buffer without a test; a full buffer is
        emptied the same way (a branch that is almost never taken)."""
        dst = out["compact_" + kind]

        @ti.func
        def flush(i, xi, buf, c):
            acc = ti.Vector.zero(ti.f32, 2)
            for m in range(c):
                j = buf[m]
                r = xi - x[j]
                f = pair(i, j, r, r.dot(r))
                acc += f
                if ti.static(kind == "half"):
                    dst[j] = dst[j] - f * (rho[i] / rho[j])
            return acc

        @ti.func
        def gather(i, xi, lo, hi, buf, c, acc):
            for j in range(lo, hi):
                r = xi - x[j]
                r2 = r.dot(r)
                buf[c] = j
                c += ti.select((r2 < s2) & (r2 > 0.0), 1, 0)
                if c == room:
                    acc += flush(i, xi, buf, c)
                    c = 0
            return buf, c, acc

        @ti.func
        def particle(i):
            xi = x[i]
            cx, cy = cell_of(xi)
            buf = ti.Vector.zero(ti.i32, room)
            c = 0
            acc = ti.Vector.zero(ti.f32, 2)
            if ti.static(kind == "full"):
                for dy in ti.static(range(-1, 2)):
                    yy = cy + dy
                    if 0 <= yy < ncy:
                        lo, hi = row(cx, yy)
                        buf, c, acc = gather(i, xi, lo, hi, buf, c, acc)
            else:
                _, own_end = row(cx, cy)
                buf, c, acc = gather(i, xi, i + 1, own_end, buf, c, acc)
                if cy + 1 < ncy:
                    lo, hi = row(cx, cy + 1)
                    buf, c, acc = gather(i, xi, lo, hi, buf, c, acc)
            return acc + flush(i, xi, buf, c)

        if kind == "half":
            @ti.func
            def cell(cx, cy):
                c = cx + ncx * cy
                for i in range(cs[c], cs[c + 1]):
                    dst[i] = dst[i] + particle(i)
            return colour_kernel(n, ncx, ncy, dst, cell)

        @ti.kernel
        def walk():
            for i in range(n):
                dst[i] = particle(i)
        return walk

    for kind, b in builds.items():
        off[kind].fill(0)
        b()
        total = int(off[kind][n])
        if total > nbr[kind].shape[0]:
            raise RuntimeError(f"{kind} list: {total} entries exceed the room for {nbr[kind].shape[0]}")
    ti.sync()
    build_ms = {k: [] for k in builds}
    for _ in range(repeats):
        for k, b in builds.items():
            t0 = time.perf_counter()
            b()
            ti.sync()
            build_ms[k].append((time.perf_counter() - t0) * 1e3)
    entries = {k: int(off[k][n]) / n for k in builds}
    walks = {"list_full": make_full(True), "list_full_nt": make_full(False),
             "list_half": make_half(True), "list_half_nt": make_half(False),
             "compact_full": make_compacted("full", 32), "compact_half": make_compacted("half", 16)}
    info = {"build_ms": build_ms, "build_ms_median": {k: float(np.median(v)) for k, v in build_ms.items()},
            "entries_per_particle": entries, "sums": out}
    return walks, info


def save_lists(args, argv, results, started) -> int:
    """The section verlet_list: the list walks beside the cell walks, and what a list costs."""
    from _common import load_average, save_benchmark, short_machine

    rows = ["| threads | particles | gather: cells / compacted / list, test / list, no test [ms] "
            "| pair once: cells / compacted / list, test / list, no test [ms] | build full / half list [ms] "
            "| entries per particle, full / half | list bytes per particle, full / half |",
            "|---|---|---|---|---|---|---|"]
    for r in results:
        m, b, e = r["ms_median"], r["build_ms_median"], r["entries_per_particle"]
        rows.append(f"| {r['threads']} | {r['particles']:,} | {m['full']:.2f} / {m['compact_full']:.2f} / "
                    f"{m['list_full']:.2f} / {m['list_full_nt']:.2f} | {m['half']:.2f} / {m['compact_half']:.2f} / "
                    f"{m['list_half']:.2f} / {m['list_half_nt']:.2f} | {b['full']:.2f} / {b['half']:.2f} | "
                    f"{e['full']:.1f} / {e['half']:.1f} | {4 * (e['full'] + 1):.0f} / {4 * (e['half'] + 1):.0f} |")
    worst = max(max(r["list_difference"].values()) for r in results)
    largest = max(r["max_sum"] for r in results)
    machine, load = short_machine(), load_average()
    text = f"""## Verlet lists: the walks over a neighbour list (stand-alone micro-benchmark)

Command: `python scripts/benchmark_half_stencil.py {' '.join(argv if argv is not None else sys.argv[1:])}`
({time.strftime('%Y-%m-%d %H:%M')}, {machine}, load average {load:.1f} at the end, {time.time() - started:.0f} s
in all). The lattice and pair term of the half-stencil section; the lists hold the particles within
2h + {args.lists:g} h of each particle, made from the link cells (a count pass, a serial prefix sum, a fill
pass), "full" for a gather walk and "half" for the pair-once walk. A list walk either tests r < 2h for
each entry ("test") or adds every entry (the spline's gradient is an exact zero beyond 2h).
"Compacted" is a cell walk without a list: a particle's candidates within 2h are first collected
into a local buffer without a branch, then the pair term runs over the buffer without a test. Medians
of {args.repeats} calls per walk, the walks taking turns. Every list walk gave its cell walk's sums
(largest difference {worst:.1e}, of sums up to {largest:.1e}: the rounding of f32). Bytes per
particle: the offset and the entries, 4 B each.

{chr(10).join(rows)}
"""
    save_benchmark(args.out, "verlet_list", machine, results, text)
    return 0


def save_vector(args, argv, results, started) -> int:
    """The section vector_walk: the vectorisable gather walks beside the branching ones."""
    from _common import load_average, save_benchmark, short_machine

    def widths(r, k):
        w = r["vectorised"][k]
        return ", ".join(f"{c} x {n}" for n, c in w.items() if int(n) >= 4) or "none"

    rows = ["| threads | particles | gather (branch) [ms] | pair once [ms] | masked [ms] | padded to "
            f"{PAD} [ms] | chunks of {CHUNK} [ms] | one range, chunks of {CHUNK} [ms] | vectors of 4 floats or more "
            "in the IR: masked / padded / chunks / one range (count x width) |",
            "|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        m = r["ms_median"]
        rows.append(f"| {r['threads']} | {r['particles']:,} | {m['full']:.2f} | {m['half']:.2f} | "
                    + " | ".join(f"{m[k]:.2f}" for k in VECTOR_WALKS) + " | "
                    + " / ".join(widths(r, k) for k in VECTOR_WALKS) + " |")
    worst = max(max(r["vector_difference"].values()) for r in results)
    largest = max(r["max_sum"] for r in results)
    machine, load = short_machine(), load_average()
    text = f"""## The gather walk without a branch: vectorised across a row (stand-alone micro-benchmark)

Command: `python scripts/benchmark_half_stencil.py {' '.join(argv if argv is not None else sys.argv[1:])}`
({time.strftime('%Y-%m-%d %H:%M')}, {machine}, load average {load:.1f} at the end, {time.time() - started:.0f} s
in all). The lattice and pair term of the half-stencil section. "gather" and "pair once" are its two walks,
with a branch on r < 2h. The other four compute the pair term for every candidate and multiply it by zero
outside the support, so that the loop body has no branch and LLVM's loop vectoriser can take 8
candidates at a time (`vector_walks` in the script): "masked" keeps the rows' loops, "padded" runs each
row on to a multiple of {PAD} candidates (the vector loop's step) with the surplus lanes masked, "chunks"
takes each row in chunks of {CHUNK} candidates (a constant trip count), "one range" runs the three rows as
one range, a lane's index picked from its row (gathered loads). The last column counts the float vectors of each
walk's optimised LLVM IR. Every vector walk gave the gather walk's sums (largest difference
{worst:.1e}, of sums up to {largest:.1e}: f32 summed in another order). Medians of {args.repeats} calls
per walk, the walks taking turns.

{chr(10).join(rows)}
"""
    save_benchmark(args.out, "vector_walk", machine, results, text)
    return 0


def _lattices(text: str) -> str:
    """--sizes checked: comma-separated NXxNY of whole numbers of at least 3 (a usage error, not a traceback)."""
    for size in text.split(","):
        parts = size.split("x")
        if len(parts) != 2 or not all(p.isdigit() and int(p) >= 3 for p in parts):
            raise argparse.ArgumentTypeError(f"expected comma-separated NXxNY lattices (e.g. 120x100), got {text!r}")
    return text


def main(argv=None) -> int:
    from _common import number_list

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="120x100,300x260", type=_lattices,
                    help="lattices NXxNY (default ~12k and 78k particles)")
    ap.add_argument("--threads", default="1,2", type=number_list(int, 1))
    ap.add_argument("--repeats", type=int, default=15)
    from _common import out_folder
    ap.add_argument("--out", type=out_folder, default=ROOT / "docs")
    ap.add_argument("--lists", type=float, metavar="SKIN",
                    help="also the Verlet-list walks, lists to 2h + SKIN h (section verlet_list)")
    ap.add_argument("--vector", action="store_true",
                    help="also the gather walk in vectorisable forms (section vector_walk)")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.vector and args.lists is not None:
        ap.error("--vector and --lists write different sections: give one of them")
    if args.child:
        t, nx, ny = (int(v) for v in args.child.split(","))
        print("RESULT " + json.dumps(child(t, nx, ny, args.repeats, args.lists, args.vector)))
        return 0
    from _common import child_result, load_average, save_benchmark, short_machine

    started = time.time()
    results = []
    for t in (int(v) for v in args.threads.split(",")):
        for size in args.sizes.split(","):
            nx, ny = (int(v) for v in size.split("x"))
            r, stderr = child_result([sys.executable, __file__, "--child", f"{t},{nx},{ny}", "--repeats",
                                      str(args.repeats)] + ([] if args.lists is None else ["--lists", str(args.lists)])
                                     + (["--vector"] if args.vector else []))
            if r is None:
                print(f"{t} threads, {size}: failed\n{stderr[-2000:]}", file=sys.stderr)
                return 1
            results.append(r)
            m = r["ms_median"]
            print(f"{t} thread(s), {r['particles']:,} particles: full {m['full']:.2f} ms, half {m['half']:.2f} ms "
                  f"(half / full {m['half'] / m['full']:.2f}); max difference {r['max_difference']:.2e} of "
                  f"{r['max_sum']:.2e}", flush=True)
    if args.lists is not None:
        return save_lists(args, argv, results, started)
    if args.vector:
        return save_vector(args, argv, results, started)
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
    from _common import run_main

    raise SystemExit(run_main(main))

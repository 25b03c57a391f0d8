"""Link cells: counting-sort binning that reorders particles by cell, and the one
neighbour walk every pair term uses.

Cells are at least 2h wide (the kernel support), so the neighbours of a particle lie in
the 3^d cells around its own (or, with ``reach`` 2, at least h wide and the 5^d cells around).
After ``bin_and_reorder`` particles of a cell are contiguous in memory, in a deterministic
order (cell, then previous index), so repeated runs give bit-identical sums.

Periodic axes wrap the cell index. A periodic axis may carry a shift s: a particle leaving
through the max face re-enters at the min face moved by (-L e_axis + s). A pair across the
seam is seen through the image of particle i in j's frame, q = x_i + T with
T = +L e_axis - s (i near the min face looking across it) or -L e_axis + s (near the max
face); the cells searched on the other axes are those around q, which handles shifts that
are not a whole number of cells.
"""

import math
from dataclasses import dataclass

import numpy as np
import taichi as ti

SCAN_BLOCK = 512


@dataclass(frozen=True)
class GridSpec:
    """Run-time grid numbers; ``periodic`` (which axes) is compile-time structure."""

    origin: tuple[float, ...]
    cell_size: tuple[float, ...]
    ncell: tuple[int, ...]
    period: tuple[float, ...]
    shift: tuple[tuple[float, ...], ...]  # per axis, the shift vector (zeros if none)
    periodic: tuple[bool, ...]

    @property
    def total(self) -> int:
        return int(np.prod(self.ncell))


def make_grid_spec(dim: int, support: float, lo, hi, periodic: dict[int, tuple[float, ...]],
                   domain_lo, domain_hi, reach: int = 1, floor: float | None = None) -> GridSpec:
    """Cells of size >= ``support`` / ``reach`` covering [lo, hi]; periodic axes span the domain
    exactly.

    ``periodic`` maps axis -> shift vector. On a periodic axis the cell size is
    L / floor(L reach / support), so whole cells tile the period; at least 2 reach + 1 cells are
    needed so that the cells around a particle are distinct. Where the period is too short for
    that many cells of the preferred size, ``floor`` (<= ``support``, the smallest acceptable
    size times ``reach``) lets the cells shrink to exactly 2 reach + 1 over the period.
    """
    floor = support if floor is None else min(floor, support)
    support = support / reach
    origin, size, ncell, period, shift, per = [], [], [], [], [], []
    for a in range(dim):
        if a in periodic:
            length = float(domain_hi[a] - domain_lo[a])
            n = int(math.floor(length / support * (1 + 1e-12)))
            if n < 2 * reach + 1 and length / (2 * reach + 1) * reach >= floor * (1 - 1e-12):
                n = 2 * reach + 1
            if n < 2 * reach + 1:
                raise ValueError(f"periodic axis {a}: length {length:g} m holds {n} link cells of size "
                                 f">= {floor:g} m / {reach}; at least {2 * reach + 1} are needed")
            origin.append(float(domain_lo[a]))
            size.append(length / n)
            ncell.append(n)
            period.append(length)
            shift.append(tuple(float(s) for s in periodic[a]))
            per.append(True)
        else:
            o = float(lo[a]) - 0.5 * support
            n = int(math.ceil((float(hi[a]) + 0.5 * support - o) / support)) + 1
            origin.append(o)
            size.append(support)
            ncell.append(max(n, 1))
            period.append(0.0)
            shift.append(tuple(0.0 for _ in range(dim)))
            per.append(False)
    return GridSpec(tuple(origin), tuple(size), tuple(ncell), tuple(period), tuple(shift), tuple(per))


def pair_once_cells_unsupported(dim: int, periodic, reach: int) -> str | None:
    """Why the pair-once walk cannot run on link cells of this dimension, periodicity (one flag per
    axis) and reach, or None: it walks 2D strips along an axis that is not periodic."""
    if dim != 2:
        return f"it is written for 2D (dim = {dim})"
    if all(periodic):
        return "it needs an axis that is not periodic"
    if reach not in (1, 2):
        return f"it walks cells of reach 1 or 2 (numerics.link_cell_reach = {reach})"
    return None


@ti.data_oriented
class LinkCells:
    """Cell lists over a fixed grid; ``cell_capacity`` >= the number of cells. A walk visits the
    cells within ``reach`` cells of a particle's own (compile-time): 1 for cells as wide as the
    support, 2 for cells half as wide, which visits fewer candidates (in 2D 25 h^2 of area for
    36 h^2 with reach 1) in more, shorter rows."""

    def __init__(self, dim: int, capacity: int, cell_capacity: int, real, periodic: tuple[bool, ...],
                 shifted: bool = False, reach: int = 1, serial: bool = False):
        self.dim = dim
        self.serial = bool(serial)
        self.reach = int(reach)
        self.real = real
        self.periodic = tuple(bool(p) for p in periodic)
        self.shifted = bool(shifted)
        # cells along the first non-periodic axis are contiguous in memory, so the three
        # cells of a stencil row are one range of particles
        free = [a for a in range(dim) if not self.periodic[a]]
        self.row_axis = free[0] if free else -1
        self.axis_order = ([self.row_axis] if free else []) + [a for a in range(dim) if a != self.row_axis]
        self.others = [a for a in range(dim) if a != self.row_axis]
        self.stencil = [(-self.reach, self.reach + 1)] * len(self.others)
        self.cell_capacity = cell_capacity
        self.nblocks_cap = (cell_capacity + SCAN_BLOCK - 1) // SCAN_BLOCK
        self.cell_count = ti.field(ti.i32, cell_capacity)
        self.cell_start = ti.field(ti.i32, cell_capacity + 2)
        self.block_sum = ti.field(ti.i32, self.nblocks_cap + 1)
        self.cell_of = ti.field(ti.i32, capacity)
        self.order = ti.field(ti.i32, capacity)
        vec = ti.types.vector(dim, real)
        self.grid = ti.Struct.field(
            {"origin": vec, "inv_size": vec, "ncell": ti.types.vector(dim, ti.i32),
             "stride": ti.types.vector(dim, ti.i32), "period": vec, "total": ti.i32,
             "shift": ti.types.matrix(dim, dim, real)},
            shape=())
        self.spec: GridSpec | None = None
        self.pairs: list = []
        # the pair-once walk (for_each_pair_once): strips of cells along the row axis, taken in
        # colours so that no two strips of a pass write the same particle (a strip writes itself and
        # the reach strips above, so a colour is every (reach + 1)-th strip); on a periodic strip axis
        # whose length is no multiple of reach + 1, the last strips have colours of their own
        self.strip_axis = self.others[0] if len(self.others) == 1 else -1
        periodic_strips = self.strip_axis >= 0 and self.periodic[self.strip_axis]
        self.n_colours = (self.reach + 1) + (self.reach if periodic_strips else 0)

    def set_grid(self, spec: GridSpec) -> None:
        if spec.total + 1 > self.cell_capacity:
            raise ValueError(f"grid of {spec.total} cells exceeds the cell capacity {self.cell_capacity}")
        stride = [1] * self.dim
        run = 1
        for a in self.axis_order:
            stride[a] = run
            run *= spec.ncell[a]
        g = self.grid[None]
        g.origin = list(spec.origin)
        g.inv_size = [1.0 / s for s in spec.cell_size]
        g.ncell = list(spec.ncell)
        g.stride = stride
        g.period = list(spec.period)
        g.total = spec.total
        g.shift = [list(row) for row in spec.shift]
        self.grid[None] = g
        self.spec = spec

    # ------------------------------------------------------------------ cell index
    @ti.func
    def cell_coord(self, x):
        g = self.grid[None]
        c = ti.Vector.zero(ti.i32, self.dim)
        for a in ti.static(range(self.dim)):
            k = ti.cast(ti.floor((x[a] - g.origin[a]) * g.inv_size[a]), ti.i32)
            c[a] = ti.min(ti.max(k, 0), g.ncell[a] - 1)
        return c

    @ti.func
    def flat(self, c):
        g = self.grid[None]
        k = 0
        for a in ti.static(range(self.dim)):
            k += c[a] * g.stride[a]
        return k

    # ------------------------------------------------------------------ binning
    def register(self, pairs: list[tuple[object, object]]) -> None:
        """Fields that the reorder permutes into cell order, each with a scratch field of the
        same shape and type, which fields of one type may share (compile-time: set once,
        before the first bin)."""
        self.pairs = list(pairs)

    @ti.func
    def count(self, i, xi, alive=True):
        """Bin particle i at x_i; a particle that is not alive goes to an extra bin after the
        last cell, so the sort moves it past the end of the active range and ``build`` drops
        it. Counts are zero between binnings (the scatter leaves them so)."""
        c = self.grid[None].total
        if alive:
            c = self.flat(self.cell_coord(xi))
        self.cell_of[i] = c
        ti.atomic_add(self.cell_count[c], 1)

    @ti.func
    def build(self, n):
        """After ``count`` for every particle: cell starts (prefix sum), particle order by
        (cell, previous index), and the registered fields permuted into that order.
        Called at a kernel's top level, each loop here is a pass of its own: parallel, or serial on
        the calling thread when the cells were made with ``serial`` (runtime.light_passes)."""
        total = self.grid[None].total
        bins = total + 1  # the cells and the bin of removed particles
        nblocks = (bins + SCAN_BLOCK - 1) // SCAN_BLOCK
        ti.loop_config(serialize=self.serial)
        for b in range(nblocks):
            s = 0
            for k in range(b * SCAN_BLOCK, ti.min((b + 1) * SCAN_BLOCK, bins)):
                s += self.cell_count[k]
            self.block_sum[b] = s
        ti.loop_config(serialize=True)  # (a parallel task of one iteration would still be dispatched)
        for _ in range(1):  # one serial pass over the block sums
            run = 0
            for b in range(nblocks):
                s = self.block_sum[b]
                self.block_sum[b] = run
                run += s
            self.block_sum[nblocks] = run
        ti.loop_config(serialize=self.serial)
        for b in range(nblocks):
            run = self.block_sum[b]
            for k in range(b * SCAN_BLOCK, ti.min((b + 1) * SCAN_BLOCK, bins)):
                self.cell_start[k] = run
                run += self.cell_count[k]
        self.cell_start[bins] = self.block_sum[nblocks]
        ti.loop_config(serialize=self.serial)
        for i in range(n[None]):
            c = self.cell_of[i]
            old = ti.atomic_sub(self.cell_count[c], 1)
            # ascending slots in visiting order: a serial pass leaves each cell sorted already
            self.order[self.cell_start[c + 1] - old] = i
        # the order within a cell made deterministic: ascending previous index
        ti.loop_config(serialize=self.serial)
        for c in range(total):
            lo = self.cell_start[c]
            hi = self.cell_start[c + 1]
            for k in range(lo + 1, hi):
                key = self.order[k]
                m = k - 1
                while m >= lo and self.order[m] > key:
                    self.order[m + 1] = self.order[m]
                    m -= 1
                self.order[m + 1] = key
        for pair in ti.static(self.pairs):  # fields of one type share their scratch: one at a time
            ti.loop_config(serialize=self.serial)
            for k in range(n[None]):
                pair[1][k] = pair[0][self.order[k]]
            ti.loop_config(serialize=self.serial)
            for k in range(n[None]):
                pair[0][k] = pair[1][k]
        n[None] = self.cell_start[total]  # removed particles are now past the end

    @ti.kernel
    def bin_and_reorder(self, x: ti.template(), n: ti.template()):
        """Bin particles by cell and permute the registered fields into cell order."""
        ti.loop_config(serialize=self.serial)
        for i in range(n[None]):
            self.count(i, x[i])
        self.build(n)

    # ------------------------------------------------------------------ the walks
    def pair_once_unsupported(self) -> str | None:
        """Why ``for_each_pair_once`` cannot walk these cells (None: it can)."""
        return pair_once_cells_unsupported(self.dim, self.periodic, self.reach)

    @ti.func
    def strip_colour(self, s, ns):
        period = ti.static(self.reach + 1)
        col = s % period
        if ti.static(self.n_colours > period):  # a periodic strip axis: the remainder strips apart
            first_rest = ns - ns % period
            if s >= first_rest:
                col = period + s - first_rest
        return col

    @ti.func
    def for_each_pair_once(self, colour, n: ti.template(), x: ti.template(), owner: ti.template(),
                           task: ti.template(), finish: ti.template(), xr: ti.template()):
        """One pass of the pair-once walk: ``task(i, j, r_ij, acc)`` once for every pair of particles
        in neighbouring cells whose first particle i lies in a strip of this colour, with
        ``acc = owner(i)`` before i's pairs and ``finish(i, acc)`` after them. Call it at a
        kernel's top level once per colour (0 .. n_colours - 1), after ``build``.

        ``x`` are the positions the particles were binned at (they place a particle in its strip and
        row); r_ij = xr_i - xr_j, through the periodic image, from ``xr``: the same field, or positions
        within the skin of ``x`` (the continuity walk's midpoints), whose pairs within 2h the cells
        around ``x`` still hold.

        A strip is a row of cells along the row axis. Particle i meets the later particles of its
        own cell, the particles of the next ``reach`` cells of its row and those of the 2 reach + 1
        cells around its own in each of the ``reach`` strips above (across the seam of a periodic
        strip axis, through the image of i, the cells around the image where the axis carries a
        shift): half the (2 reach + 1)^2 stencil, so that each pair comes once. A strip writes itself
        and the strips above, so strips of one colour (every (reach + 1)-th strip) never write the
        same particle and the task may update j without atomics. The strips are found by their
        first particle, so the parallel loop runs over particles (a loop over the few strips would
        stay on one thread). Each particle's sums come in a fixed order: the results do not depend
        on the threads.
        """
        g = self.grid[None]
        R = ti.static(self.row_axis)
        S = ti.static(self.strip_axis)
        reach = ti.static(self.reach)
        for k in range(n[None]):
            ns = g.ncell[S]
            s = self.cell_coord(x[k])[S]
            base = s * g.stride[S]
            if k == self.cell_start[base] and self.strip_colour(s, ns) == colour:
                ncr = g.ncell[R]
                for i in range(k, self.cell_start[base + ncr]):
                    xi = x[i]
                    ri = xr[i]
                    cr = self.cell_coord(xi)[R]
                    acc = owner(i)
                    for j in range(i + 1, self.cell_start[base + ti.min(cr + reach, ncr - 1) + 1]):
                        task(i, j, ri - xr[j], acc)
                    for a in ti.static(range(1, reach + 1)):
                        above = s + a
                        has_above = above < ns
                        q_off = ti.Vector.zero(self.real, self.dim)
                        seam = False
                        if ti.static(self.periodic[S]):
                            if above >= ns:  # a strip at the start, across the seam
                                above -= ns
                                has_above = True
                                seam = True
                                q_off[S] = -g.period[S]  # i's image in that strip's frame (moved by the shift)
                                for b in ti.static(range(self.dim)):
                                    q_off[b] += g.shift[S, b]
                        if has_above:
                            up = above * g.stride[S]
                            ca = cr
                            if ti.static(self.shifted):
                                if seam:  # a shift need not be a whole number of cells: the cells around the image
                                    ca = self.cell_coord(xi + q_off)[R]
                            qi = ri + q_off
                            for j in range(self.cell_start[up + ti.max(ca - reach, 0)],
                                           self.cell_start[up + ti.min(ca + reach, ncr - 1) + 1]):
                                task(i, j, qi - xr[j], acc)
                    finish(i, acc)

    @ti.func
    def for_each_neighbor(self, i, xi, x: ti.template(), task: ti.template(), acc: ti.template()):
        """Call ``task(i, j, r_ij, acc)`` for every particle j in the 3^d cells around x_i.

        r_ij = x_i - x_j through the periodic image. j == i is included and so are pairs
        beyond 2h: tasks test the distance (r_ij = 0 for j == i).
        """
        g = self.grid[None]
        ci = self.cell_coord(xi)
        R = ti.static(self.row_axis)
        others = ti.static(self.others)
        for off in ti.static(ti.grouped(ti.ndrange(*self.stencil))):
            cc = ci
            q = xi
            # periodic axes: wrap the index, move the query point into j's frame
            for n_, a in ti.static(enumerate(others)):
                cc[a] = ci[a] + off[n_]
                if ti.static(self.periodic[a]):
                    if cc[a] < 0:
                        cc[a] += g.ncell[a]
                        for b in ti.static(range(self.dim)):
                            q[b] -= g.shift[a, b]
                        q[a] += g.period[a]
                    elif cc[a] >= g.ncell[a]:
                        cc[a] -= g.ncell[a]
                        for b in ti.static(range(self.dim)):
                            q[b] += g.shift[a, b]
                        q[a] -= g.period[a]
            valid = True
            for n_, a in ti.static(enumerate(others)):
                if ti.static(not self.periodic[a]):
                    if ti.static(self.shifted):
                        k = ti.cast(ti.floor((q[a] - g.origin[a]) * g.inv_size[a]), ti.i32)
                        cc[a] = ti.min(ti.max(k, 0), g.ncell[a] - 1) + off[n_]
                    if cc[a] < 0 or cc[a] >= g.ncell[a]:
                        valid = False
            if valid:
                if ti.static(R >= 0):
                    # the row: 2 reach + 1 consecutive cells along the row axis, one particle range
                    kr = ci[R]
                    if ti.static(self.shifted):
                        kr = ti.min(ti.max(ti.cast(ti.floor((q[R] - g.origin[R]) * g.inv_size[R]), ti.i32), 0),
                                    g.ncell[R] - 1)
                    lo_c = cc
                    lo_c[R] = ti.max(kr - self.reach, 0)
                    hi_c = cc
                    hi_c[R] = ti.min(kr + self.reach, g.ncell[R] - 1)
                    for j in range(self.cell_start[self.flat(lo_c)], self.cell_start[self.flat(hi_c) + 1]):
                        task(i, j, q - x[j], acc)
                else:
                    c = self.flat(cc)
                    for j in range(self.cell_start[c], self.cell_start[c + 1]):
                        task(i, j, q - x[j], acc)

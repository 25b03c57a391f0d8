"""The link-cell walk finds exactly the pairs a brute-force search finds."""
import numpy as np
import pytest
import taichi as ti

from sph_taichi.neighbors import LinkCells, make_grid_spec
from conftest import ROOT

MAXN = 160


def binned(x: np.ndarray, cell_min: float, lo, hi, periodic: dict, reach=1, serial=False):
    """Points x binned into link cells and reordered by cell: (grid, cells, positions, ids, count),
    the ids giving each reordered point's index in x."""
    n, dim = x.shape
    spec = make_grid_spec(dim, cell_min, x.min(0), x.max(0), periodic, lo, hi, reach)
    xf = ti.Vector.field(dim, ti.f64, n)
    ids = ti.field(ti.i32, n)
    count = ti.field(ti.i32, ())
    count[None] = n
    xf.from_numpy(x)
    ids.from_numpy(np.arange(n, dtype=np.int32))
    shifted = any(any(v != 0 for v in s) for s in periodic.values())
    cells = LinkCells(dim, n, spec.total + 8, ti.f64, tuple(a in periodic for a in range(dim)), shifted, reach,
                      serial=serial)
    cells.set_grid(spec)
    cells.register([(xf, ti.Vector.field(dim, ti.f64, n)), (ids, ti.field(ti.i32, n))])
    cells.bin_and_reorder(xf, count)
    return spec, cells, xf, ids, count


def walk_neighbours(x: np.ndarray, radius: float, lo, hi, periodic: dict, cell_min=None, reach=1, serial=False):
    """Neighbour id sets from LinkCells.for_each_neighbor (after the reorder), the grid and the
    permutation the reorder applied."""
    n, dim = x.shape
    spec, cells, xf, ids, count = binned(x, cell_min or radius, lo, hi, periodic, reach, serial)
    nb = ti.field(ti.i32, (n, MAXN))
    cnt = ti.field(ti.i32, n)
    r2max = radius * radius

    @ti.func
    def task(i, j, r, acc: ti.template()):
        if r.dot(r) < r2max and i != j:
            if acc.c < MAXN:
                nb[i, acc.c] = ids[j]
            acc.c += 1

    @ti.kernel
    def walk():
        for i in range(n):
            acc = ti.Struct(c=0)
            cells.for_each_neighbor(i, xf[i], xf, task, acc)
            cnt[i] = acc.c

    walk()
    c, table, order = cnt.to_numpy(), nb.to_numpy(), ids.to_numpy()
    assert c.max() < MAXN
    out = [None] * n
    for k in range(n):
        out[order[k]] = set(table[k, : c[k]].tolist())
    # the reorder is a permutation that keeps positions with their ids
    xs = xf.to_numpy()
    np.testing.assert_array_equal(xs, x[order])
    return out, spec, order


def brute_force(x: np.ndarray, radius: float, lo, hi, periodic: dict):
    """All pairs closer than radius, over the images x_j + m (L e_a - s_a), m in {-1, 0, 1}."""
    n, dim = x.shape
    images = [np.zeros(dim)]
    for a, s in periodic.items():
        L = hi[a] - lo[a]
        step = np.zeros(dim)
        step[a] = L
        step -= np.asarray(s, float)
        images = [im + m * step for im in images for m in (-1, 0, 1)]
    d2 = np.full((n, n), np.inf)
    for im in images:
        diff = x[:, None, :] - (x[None, :, :] + im)
        d2 = np.minimum(d2, (diff**2).sum(-1))
    np.fill_diagonal(d2, np.inf)
    return [set(np.nonzero(d2[i] < radius * radius)[0].tolist()) for i in range(n)]


CASES = {
    "closed": {},
    "periodic_x": {0: (0.0, 0.0)},
    "periodic_x_shift": {0: (0.0, 0.137)},
    "periodic_xy": {0: (0.0, 0.0), 1: (0.0, 0.0)},
    "periodic_y": {1: (0.0, 0.0)},
}


@pytest.mark.parametrize("reach", [1, 2])
@pytest.mark.parametrize("case", list(CASES))
def test_random_points_2d(ti64, case, reach):
    rng = np.random.default_rng(7)
    lo, hi = np.array([0.0, 0.0]), np.array([1.0, 0.6])
    periodic = CASES[case]
    x = rng.random((1500, 2)) * (hi - lo) + lo
    if 0 in periodic and periodic[0][1] != 0:
        # a stepped channel: points between two shifted floors, so pairs cross the seam
        x[:, 1] = 0.1 + 0.3 * rng.random(len(x)) - 0.137 * x[:, 0]
        lo, hi = np.array([0.0, -0.2]), np.array([1.0, 0.6])
    radius = 0.06
    got, spec, _ = walk_neighbours(x, radius, lo, hi, periodic, reach=reach)
    want = brute_force(x, radius, lo, hi, periodic)
    assert got == want
    assert all(w * reach >= radius for w in spec.cell_size) and all(w * reach < 1.5 * radius for w in spec.cell_size)
    assert np.mean([len(s) for s in want]) > 10


@pytest.mark.parametrize("reach", [1, 2])
def test_points_on_cell_faces(ti64, reach):
    """A lattice whose rows and columns lie exactly on cell faces, and pairs exactly one
    cell apart: the strict r < 2h test and the cell index agree with brute force."""
    radius = 0.05
    g = np.arange(0, 21) * (radius / 2)
    x = np.stack([m.ravel() for m in np.meshgrid(g, g, indexing="ij")], axis=1)
    lo, hi = np.array([0.0, 0.0]), np.array([0.5 + radius / 2, 0.5 + radius / 2])
    for periodic in ({}, {0: (0.0, 0.0)}):
        got, spec, _ = walk_neighbours(x, radius, lo, hi, periodic, reach=reach)
        assert got == brute_force(x, radius, lo, hi, periodic)


@pytest.mark.parametrize("reach", [1, 2])
def test_random_points_3d_with_periodic_z(ti64, reach):
    rng = np.random.default_rng(11)
    lo, hi = np.zeros(3), np.array([0.5, 0.4, 0.3])
    x = rng.random((1200, 3)) * hi
    radius = 0.07
    periodic = {2: (0.0, 0.0, 0.0)}
    got, _, _ = walk_neighbours(x, radius, lo, hi, periodic, reach=reach)
    assert got == brute_force(x, radius, lo, hi, periodic)


def test_too_short_periodic_axis_is_refused():
    with pytest.raises(ValueError, match="at least 3"):
        make_grid_spec(2, 0.1, [0, 0], [0.25, 1], {0: (0.0, 0.0)}, [0, 0], [0.25, 1])
    make_grid_spec(2, 0.1, [0, 0], [0.25, 1], {0: (0.0, 0.0)}, [0, 0], [0.25, 1], reach=2)  # 5 cells of 0.05
    with pytest.raises(ValueError, match="at least 5"):
        make_grid_spec(2, 0.1, [0, 0], [0.24, 1], {0: (0.0, 0.0)}, [0, 0], [0.24, 1], reach=2)


def test_short_periodic_axis_narrows_cells_down_to_the_floor():
    # 0.28 holds 2 cells of the preferred 0.1; a floor of 0.09 lets 3 cells of 0.0933 tile it
    spec = make_grid_spec(2, 0.1, [0, 0], [0.28, 1], {0: (0.0, 0.0)}, [0, 0], [0.28, 1], floor=0.09)
    assert spec.ncell[0] == 3 and spec.cell_size[0] == pytest.approx(0.28 / 3)
    assert spec.cell_size[1] == pytest.approx(0.1)  # the free axis keeps the preferred width
    with pytest.raises(ValueError, match="at least 3"):
        make_grid_spec(2, 0.1, [0, 0], [0.28, 1], {0: (0.0, 0.0)}, [0, 0], [0.28, 1], floor=0.095)


def test_light_passes_auto_is_serial_when_small_and_parallel_when_large(ti64):
    """runtime.light_passes = auto: serial for a small particle capacity (the thread-pool dispatch
    of ~20 tasks costs more than the work), parallel for a large one where there are threads to share."""
    from sph_taichi.solver import SERIAL_LIGHT_WORK, serial_light_passes

    threads = ti.lang.impl.current_cfg().cpu_max_num_threads
    assert serial_light_passes("auto", 16_384)
    assert serial_light_passes("auto", 10 * SERIAL_LIGHT_WORK) == (threads == 1)
    assert serial_light_passes("serial", 10**7) and not serial_light_passes("parallel", 1024)


def test_light_passes_auto_is_parallel_on_a_gpu(monkeypatch):
    """A serial loop on a GPU is one GPU thread: auto never picks it there, and an explicit
    'serial' is honoured with a warning."""
    from types import SimpleNamespace

    from sph_taichi.solver import serial_light_passes

    monkeypatch.setattr(ti.lang.impl, "current_cfg", lambda: SimpleNamespace(arch="Arch.cuda", cpu_max_num_threads=1))
    assert not serial_light_passes("auto", 1024)
    with pytest.warns(RuntimeWarning, match="one GPU thread"):
        assert serial_light_passes("serial", 1024)


@pytest.mark.parametrize("case", ["closed", "periodic_x_shift"])
def test_serial_binning_gives_the_parallel_order_and_the_same_pairs(ti64, case):
    """The binning and reorder as serial passes (runtime.light_passes) sort the particles into the
    same order as the parallel passes, and the walk finds the brute-force pairs."""
    rng = np.random.default_rng(3)
    lo, hi = np.array([0.0, 0.0]), np.array([1.0, 0.6])
    periodic = CASES[case]
    x = rng.random((1500, 2)) * (hi - lo) + lo
    if case == "periodic_x_shift":
        x[:, 1] = 0.1 + 0.3 * rng.random(len(x)) - 0.137 * x[:, 0]
        lo, hi = np.array([0.0, -0.2]), np.array([1.0, 0.6])
    got_s, _, order_s = walk_neighbours(x, 0.06, lo, hi, periodic, serial=True)
    got_p, _, order_p = walk_neighbours(x, 0.06, lo, hi, periodic, serial=False)
    np.testing.assert_array_equal(order_s, order_p)
    assert got_s == got_p == brute_force(x, 0.06, lo, hi, periodic)


def pair_once_walk(x: np.ndarray, radius: float, lo, hi, periodic: dict, offset=None, cell_min=None, reach=1):
    """The unordered pairs (as id pairs) that LinkCells.for_each_pair_once visits within radius,
    the number of times each was visited, the strips and colours, and whether two strips of one
    colour ever touched the same particle. With ``offset``, the particles are binned at x and the pairs
    taken at x + offset (cells of ``cell_min``, wide enough for the offsets)."""
    n, dim = x.shape
    spec, cells, xf, ids, count = binned(x, cell_min or radius, lo, hi, periodic, reach)
    xr = xf
    if offset is not None:
        xr = ti.Vector.field(dim, ti.f64, n)
        xr.from_numpy(xf.to_numpy() + offset[ids.to_numpy()])
    assert cells.pair_once_unsupported() is None
    npairs = ti.field(ti.i32, ())
    pairs = ti.field(ti.i32, (n * MAXN, 2))
    # per colour and particle: the lowest and highest strip that wrote it
    lowest = ti.field(ti.i32, (cells.n_colours, n))
    highest = ti.field(ti.i32, (cells.n_colours, n))
    lowest.fill(1 << 30)
    highest.fill(-1)
    r2max = radius * radius
    S = cells.strip_axis

    @ti.func
    def owner(i):  # called for the particles of the strips of the pass's colour only
        strip = cells.cell_coord(xf[i])[S]
        return ti.Struct(strip=strip, colour=cells.strip_colour(strip, cells.grid[None].ncell[S]))

    @ti.func
    def task(i, j, r, acc: ti.template()):
        if r.dot(r) < r2max:
            k = ti.atomic_add(npairs[None], 1)
            pairs[k, 0] = ids[i]
            pairs[k, 1] = ids[j]
            ti.atomic_min(lowest[acc.colour, j], acc.strip)
            ti.atomic_max(highest[acc.colour, j], acc.strip)

    @ti.func
    def finish(i, acc: ti.template()):
        ti.atomic_min(lowest[acc.colour, i], acc.strip)
        ti.atomic_max(highest[acc.colour, i], acc.strip)

    @ti.kernel
    def walk():
        for colour in ti.static(range(cells.n_colours)):
            cells.for_each_pair_once(colour, count, xf, owner, task, finish, xr)

    walk()
    m = npairs[None]
    got = pairs.to_numpy()[:m]
    lo_s, hi_s = lowest.to_numpy(), highest.to_numpy()
    clash = bool(np.any((hi_s >= 0) & (lo_s != hi_s)))
    return got, spec, cells.n_colours, clash


@pytest.mark.parametrize("reach", [1, 2])
@pytest.mark.parametrize("case, hi_x", [("closed", 1.0), ("periodic_x", 1.0), ("periodic_x", 0.93),
                                        ("periodic_y", 0.6), ("periodic_y", 0.57),
                                        ("periodic_x_shift", 1.0), ("periodic_x_shift", 0.93)])
def test_pair_once_walk_finds_each_pair_once_and_keeps_colours_apart(ti64, case, hi_x, reach):
    """The pair-once walk (runtime.pair_walk: once) visits every brute-force pair exactly once, with
    cells as wide as the support (reach 1) and half as wide (reach 2), across periodic seams too (also
    one with a shift that is not a whole number of cells), with numbers of strips on the periodic strip
    axis that are and are not multiples of reach + 1, and no two strips of one colour touch the same
    particle (so the walk needs no atomics)."""
    rng = np.random.default_rng(5)
    periodic = CASES[case]
    lo, hi = np.array([0.0, 0.0]), np.array([1.0, 0.6])
    hi[1 if case == "periodic_y" else 0] = hi_x  # periodic_y: the y extent; else the x extent
    x = rng.random((1500, 2)) * (hi - lo) + lo
    if case == "periodic_x_shift":  # a stepped channel: between two shifted floors, pairs across the seam
        x[:, 1] = 0.1 + 0.3 * rng.random(len(x)) - 0.137 * x[:, 0] / hi_x
        lo, hi = np.array([0.0, -0.2]), np.array([hi_x, 0.6])
    radius = 0.06
    got, spec, colours, clash = pair_once_walk(x, radius, lo, hi, periodic, reach=reach)
    want = brute_force(x, radius, lo, hi, periodic)
    unordered = [tuple(sorted(p)) for p in got.tolist()]
    assert len(unordered) == len(set(unordered)), "a pair was visited twice"
    expected = {(i, j) for i in range(len(x)) for j in want[i] if i < j}
    assert set(unordered) == expected
    assert not clash
    strip_axis = 0 if case.startswith("periodic_x") else 1
    if case != "closed":
        assert colours == 2 * reach + 1
        rest = spec.ncell[strip_axis] % (reach + 1)
        if reach == 1:  # an even and an odd number of strips
            assert (rest != 0) == (hi_x in (0.93, 0.57)), spec.ncell
        else:  # 33, 31, 20 and 19 strips: no remainder strip, one and two
            assert rest == {1.0: 0, 0.93: 1, 0.6: 2, 0.57: 1}[hi_x], spec.ncell
    else:
        assert colours == reach + 1


def test_pair_once_walk_refuses_what_it_cannot_walk(ti64):
    assert LinkCells(2, 10, 10, ti.f64, (True, False), shifted=True).pair_once_unsupported() is None
    assert "periodic" in LinkCells(2, 10, 10, ti.f64, (True, True)).pair_once_unsupported()
    assert LinkCells(2, 10, 10, ti.f64, (False, False), reach=2).pair_once_unsupported() is None
    assert "2D" in LinkCells(3, 10, 10, ti.f64, (False, False, False)).pair_once_unsupported()


def test_pair_walk_auto_rule_and_refusals(monkeypatch):
    """auto walks each pair once on the CPU where the scene allows it and gathers otherwise and on a
    GPU; an explicit 'once' that the scene does not allow is a config error naming the key."""
    from types import SimpleNamespace

    from sph_taichi.config import ConfigError, load_scene
    from sph_taichi.params import derive
    from sph_taichi.solver import pair_once_walks

    from conftest import CONFIGS

    cpu = SimpleNamespace(arch="Arch.x64", cpu_max_num_threads=2)
    gpu = SimpleNamespace(arch="Arch.cuda", cpu_max_num_threads=1)
    dam = derive(load_scene(CONFIGS / "dam_break.yaml", []))
    steps = derive(load_scene(CONFIGS / "stepped_channel_d025.yaml", []))  # remove_escaped: carried
    obstacle = derive(load_scene(CONFIGS / "dam_break_obstacle_two_phase.yaml", []))
    monkeypatch.setattr(ti.lang.impl, "current_cfg", lambda: cpu)
    assert pair_once_walks("auto", dam) and not pair_once_walks("gather", dam)
    assert pair_once_walks("auto", steps)
    assert pair_once_walks("auto", obstacle)  # the wall clearance: its nearest wall merged from both ends
    monkeypatch.setattr(ti.lang.impl, "current_cfg", lambda: gpu)
    assert not pair_once_walks("auto", dam)
    with pytest.warns(RuntimeWarning, match="one GPU thread"):
        assert pair_once_walks("once", dam)
    with pytest.raises(ConfigError, match="runtime.pair_walk.*not periodic.*got 'once'"):
        derive(load_scene(CONFIGS / "poiseuille.yaml", ["runtime.pair_walk=once", "solids=[]",
                                                         "domain.periodic=[{axis: x}, {axis: y}]"]))
    monkeypatch.setattr(ti.lang.impl, "current_cfg", lambda: cpu)  # half-width cells walk each pair once too
    assert pair_once_walks("auto", derive(load_scene(CONFIGS / "dam_break.yaml", ["numerics.link_cell_reach=2"])))


def test_continuity_walk_takes_its_pairs_at_the_midpoint_positions(ti64):
    """After one step of a Taylor-Green box (periodic on both axes, f64), every particle's drho is
    Eq. 6 summed by brute force over all pairs at x^{n+1/2} = x^{n+1} - dt/2 v_h, with
    v_h = v^{n+1} - dt/2 a^{n+1} recovered from the step's end state (no shifting, no walls)."""
    from sph_taichi.physics.kernels import get_kernel
    from sph_taichi.scene.taylor_green import taylor_green_scene, taylor_green_start
    from sph_taichi.solver import Solver

    L = 1.0
    scene = taylor_green_scene(L / 20, 1.0, numerics={"precision": "f64"})
    params, particles = taylor_green_start(scene)
    solver = Solver(params, particles)
    solver.initialise()
    dt, _ = solver.next_dt()
    solver.step(dt)
    st = solver.state
    n = st.n_active
    x, v, a = (f.to_numpy()[:n] for f in (st.x, st.v, st.a))
    v_h = v - 0.5 * dt * a
    x_mid = x - 0.5 * dt * v_h
    d = x_mid[:, None, :] - x_mid[None, :, :]
    d -= L * np.round(d / L)  # the periodic image
    r = np.sqrt((d**2).sum(-1))
    np.fill_diagonal(r, np.inf)
    q = r / params.h
    grad = (params.kernel_alpha / params.h) * get_kernel(params.kernel).df_np(np.minimum(q, 2.0))
    grad = np.where(q < 2.0, grad / r, 0.0)[..., None] * d  # grad_a W_ab
    v_ab = v_h[:, None, :] - v_h[None, :, :]
    want = params.phases[0].mass * (v_ab * grad).sum(-1).sum(1)
    got = st.drho.to_numpy()[:n]
    assert np.abs(want).max() > 1e-3  # the flow compresses and stretches the fluid
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * np.abs(want).max())


CONTINUITY_SCENES = {
    # the surge running: midpoints cross cell faces
    "dam_break": ("dam_break.yaml", ["numerics.dx=0.008", "numerics.t_end=0.15", "output.interval=0.15"]),
    # air and water across the interface (mass modification light) and density diffusion within each phase,
    # walls of the tank and the obstacle, the column collapsing onto the air layer of the floor
    "two_phase": ("dam_break_obstacle_two_phase.yaml", ["numerics.dx=0.008", "numerics.t_end=0.12",
                                                        "output.interval=0.12"]),
    # the sub-grid viscosity: its velocity gradient from both ends, the no-slip walls' mirrored velocity
    "sgs": ("dam_break.yaml", ["numerics.dx=0.008", "numerics.t_end=0.15", "output.interval=0.15",
                               "numerics.sgs.enabled=true"]),
}


@pytest.mark.parametrize("scene_name", list(CONTINUITY_SCENES))
def test_pair_once_continuity_walk_gives_the_gathering_walks_drho(ti64_exact, scene_name):
    """In a developed flow, the pair-once continuity walk over the midpoints gives every fluid particle
    the drho of the gathering walk, up to the order of addition, with the terms that the scene has
    (in the two-phase scene the mass modification across the interface and the density diffusion;
    with SGS the sub-grid viscosity from the velocity gradient); each scene runs it by default on the CPU."""
    from sph_taichi.config import load_scene
    from sph_taichi.simulation import Simulation

    config, sets = CONTINUITY_SCENES[scene_name]
    scene = load_scene(ROOT / "configs" / config, sets + ["numerics.precision=f64"])
    sim = Simulation(scene)
    s = sim.solver
    assert s.continuity_once
    sim.run(progress=False)
    st = s.state
    s.cells.bin_and_reorder(st.x, st.n)  # cells of the current positions, as after a step's binning
    m = s.prm[None]
    m.dt = 0.5 * s.skin / s.last_stats["vmax"]  # the longest step the skin allows: midpoints skin / 4 off
    s.prm[None] = m

    @ti.kernel
    def once():
        s._midpoints()
        s._continuity_once()

    @ti.kernel
    def gather():
        s._continuity_gather()

    once()
    got = st.drho.to_numpy()[: st.n_active]
    got_mu = st.mu_t.to_numpy()[: st.n_active] if s.sgs else None
    gather()
    want = st.drho.to_numpy()[: st.n_active]
    fluid = st.kind.to_numpy()[: st.n_active] == 0
    g = s.grid_spec

    def cell(x):
        return np.floor((x - np.array(g.origin)) / np.array(g.cell_size)).astype(int)

    x, x_mid = st.x.to_numpy()[: st.n_active], st.x_mid.to_numpy()[: st.n_active]
    moved = (cell(x) != cell(x_mid)).any(axis=1) & fluid
    assert moved.sum() > 5  # fluid particles whose midpoint lies in another cell than their bin
    phase = st.phase.to_numpy()[: st.n_active]
    for k in range(s.n_phases):  # each phase on its own: the air's drho is far below the water's
        sel = fluid & (phase == k)
        assert sel.sum() > 50 and np.abs(want[sel]).max() > 1e-3 * s.params.phases[k].rho0
        np.testing.assert_allclose(got[sel], want[sel], rtol=0, atol=1e-10 * np.abs(want[sel]).max())
    if s.sgs:
        want_mu = st.mu_t.to_numpy()[: st.n_active]
        assert want_mu[fluid].max() > 0
        np.testing.assert_allclose(got_mu[fluid], want_mu[fluid], rtol=0, atol=1e-10 * want_mu[fluid].max())


def test_continuity_walk_gathers_where_its_pair_once_form_lacks_a_term(ti64):
    """The continuity forms other than Eq. 6 (kept for the stability study) keep the continuity walk
    gathering while the momentum walk goes each pair once; density diffusion and the sub-grid viscosity
    do not."""
    from sph_taichi.config import load_scene
    from sph_taichi.simulation import Simulation

    for sets, once in ((["numerics.continuity=eq5"], False), (["numerics.continuity=volume"], False),
                       (["numerics.sgs.enabled=true", "numerics.density_diffusion=0.1"], True)):
        scene = load_scene(ROOT / "configs" / "dam_break.yaml", ["numerics.dx=0.02"] + sets)
        s = Simulation(scene).solver
        assert s.pair_once and s.continuity_once == once, sets
        assert (s.grad_v is not None) == (once and s.sgs), sets
        if s.grad_v is not None:  # the far ends' velocity gradients are counted with the particle fields
            real = 4 if s.state.x.dtype == ti.f32 else 8
            assert s.nbytes_per_particle() == s.state.nbytes_per_particle() + 4 * real


@pytest.mark.parametrize("reach", [1, 2])
@pytest.mark.parametrize("case", ["closed", "periodic_x"])
def test_pair_once_walk_takes_its_pairs_off_the_binned_positions(ti64, case, reach):
    """Binned at x, pairs taken at positions moved off x by less than the skin (as the continuity walk's
    midpoints): every pair within the radius at the moved positions is visited exactly once, also where
    the first particle of a strip has moved into the next strip."""
    rng = np.random.default_rng(11)
    periodic = CASES[case]
    lo, hi = np.array([0.0, 0.0]), np.array([1.0, 2.0])
    x = rng.random((3000, 2)) * (hi - lo) + lo
    radius, d = 0.06, 0.01
    offset = rng.uniform(-d, d, size=x.shape)
    offset[:, 0] = np.where(case == "closed", np.clip(x[:, 0] + offset[:, 0], lo[0], hi[0]) - x[:, 0], offset[:, 0])
    offset[:, 1] = np.clip(x[:, 1] + offset[:, 1], lo[1], hi[1]) - x[:, 1]
    got, spec, colours, clash = pair_once_walk(x, radius, lo, hi, periodic, offset, cell_min=radius + 2 * d,
                                               reach=reach)
    want = brute_force(x + offset, radius, lo, hi, periodic)
    unordered = [tuple(sorted(p)) for p in got.tolist()]
    assert len(unordered) == len(set(unordered)), "a pair was visited twice"
    assert set(unordered) == {(i, j) for i in range(len(x)) for j in want[i] if i < j}
    assert not clash


@pytest.mark.parametrize("config,sets", [
    # numerics.wall_separation isolated: the continuity walk's tension test reads the fluid end's pressure
    ("dam_break_obstacle.yaml", ["numerics.dx=0.02"]),
    # the zero-gradient outlet: outflow particles take the pressure of the fluid at their mirror image
    ("channel_inflow_outflow.yaml", ["numerics.dx=0.02"]),
])
def test_the_pressure_moves_with_its_particle_where_it_is_read_before_the_equation_of_state(ti64, config, sets):
    """A step reads p in the continuity walk (wall separation) or the outlet before the equation of state runs
    anew, after the binning has reordered the particles: p must be permuted with them, or a particle takes the
    pressure of whichever particle had its slot before."""
    from sph_taichi.config import load_scene
    from sph_taichi.simulation import Simulation

    sim = Simulation(load_scene(ROOT / "configs" / config, sets))
    st = sim.solver.state
    n = st.n_active
    ids = st.id.to_numpy()
    p = st.p.to_numpy()
    p[:n] = ids[:n]  # a tag that names its particle
    st.p.from_numpy(p)
    x = st.x.to_numpy()
    x[:n] = x[:n][::-1]  # every particle (its id, rho, ...) sent to another cell's slot by the next binning
    st.x.from_numpy(x)
    sim.solver.cells.bin_and_reorder(st.x, st.n)
    moved = st.id.to_numpy()[:n]
    assert (moved != ids[:n]).mean() > 0.9
    np.testing.assert_array_equal(st.p.to_numpy()[:n], moved)


@pytest.mark.parametrize("walk", ["once", "gather"])
def test_inflow_and_outflow_particles_carry_no_sub_grid_viscosity(ti64, walk):
    """The sub-grid viscosity is the fluid's: inflow and outflow neighbours add their phase's viscosity only, not
    a value left in their slot by a fluid particle before the reorder (mu_t is not reordered, so every step
    writes it for every particle), in the pair-once walk (the CPU's) and the gather walk (the GPU's) alike."""
    from sph_taichi.config import load_scene
    from sph_taichi.simulation import Simulation

    scene = load_scene(ROOT / "configs" / "channel_inflow_outflow.yaml",
                       ["numerics.dx=0.02", "numerics.sgs.enabled=true", "numerics.max_steps=40",
                        f"runtime.pair_walk={walk}"])
    sim = Simulation(scene)
    sim.run(progress=False)
    st = sim.solver.state
    n0 = st.n_active
    was_open = st.id.to_numpy()[:n0][np.isin(st.kind.to_numpy()[:n0], (2, 3))]  # inflow or outflow before the step
    st.mu_t.fill(1.0)  # what slots may hold from before the reorder
    sim.run(progress=False, max_steps=41)
    assert sim.steps == 41
    n = st.n_active
    kind, mu_t, ids = st.kind.to_numpy()[:n], st.mu_t.to_numpy()[:n], st.id.to_numpy()[:n]
    fluid = kind == 0
    assert not np.any(mu_t[fluid] == 1.0)  # the step wrote every fluid particle's own (the fill is gone)
    assert (mu_t[fluid] > 0).sum() > 10  # the fluid's shear makes a sub-grid viscosity
    # inflow or outflow before and after the step (kinds change one way only: inflow -> fluid -> outflow), so
    # throughout its walk; not a particle the step's kick made outflow or one it injected after the walk
    open_ = np.isin(kind, (2, 3)) & np.isin(ids, was_open)
    assert open_.sum() > 10
    np.testing.assert_array_equal(mu_t[open_], 0.0)


def test_the_guard_returns_a_particle_index_past_2_to_the_24_exactly(ti32):
    """The step kernels return their maxima and the bad particle's index through an f32 vector; the index goes
    as two parts, so 16,777,217 (which one f32 rounds to 16,777,216) and the no-particle sentinel come back
    exact."""
    import taichi as ti

    from sph_taichi.solver import NONE, join_index, split_index

    wanted = [0, 1, 4095, 4096, 2**24 - 1, 2**24 + 1, 2**24 + 3, 30_000_001, NONE]
    got = ti.Vector.field(2, ti.f32, shape=len(wanted))
    src = ti.field(ti.i32, shape=len(wanted))
    src.from_numpy(np.array(wanted, dtype=np.int32))

    @ti.kernel
    def split():
        for k in src:
            got[k] = split_index(src[k])

    split()
    parts = got.to_numpy()
    assert [join_index(hi, lo) for hi, lo in parts] == wanted
    # a single f32 holds no integer past 2^24 exactly: 2^24 + 1 would read back as 2^24

"""Two phases: the compile-time switch, the air band, the two-layer tank at 1000:1, and every
formulation option compiling and stepping."""
import numpy as np
import pytest
import yaml

from sph_taichi.analysis import interface_heights, mixed_particles
from sph_taichi.config import load_scene, scene_from_dict
from sph_taichi.params import derive
from sph_taichi.scene.build import build_particles, solids_of
from sph_taichi.simulation import Simulation
from sph_taichi.state import FLUID, REMOVED

from conftest import CONFIGS


def test_single_phase_results_do_not_depend_on_the_two_phase_code(ti32):
    """The dam break with one phase compiles none of the two-phase code; the same scene with
    an unused second phase in the table compiles all of it (per-phase walls, phase lookups).
    With no air particle present the two give bit-identical particles when the compiler keeps
    the floating-point order of the source (runtime.fast_math = false; with fast math the two
    kernels may be reassociated differently, and they agreed to a few ulps in one particle)."""
    from sph_taichi.runtime import init_taichi

    init_taichi("cpu", "f32", fast_math=False)
    base = ["numerics.dx=0.0146", "numerics.t_end=0.04", "runtime.fast_math=false"]
    one = load_scene(CONFIGS / "dam_break.yaml", base)
    two = load_scene(CONFIGS / "dam_break.yaml",
                     base + ["phases.1={name: air, rho0: 1.0, mu: 1.8e-5}"])
    out = []
    for scene in (one, two):
        sim = Simulation(scene)
        summary = sim.run(progress=False)
        assert summary["status"] == "ok"
        snap = sim.snapshot()
        order = np.argsort(snap["id"])
        out.append(({k: v[order] for k, v in snap.items()}, sim.solver))
    (a, s1), (b, s2) = out
    assert s1.n_phases == 1 and s1.state.rho_w is None and s1.state.p_w is None
    assert s2.n_phases == 2 and s2.state.rho_w is not None
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_air_band_fills_the_lattice_around_the_water_without_gaps_or_overlaps():
    scene = load_scene(CONFIGS / "dam_break_obstacle_two_phase.yaml", ["numerics.dx=0.008"])
    params = derive(scene)
    ps = build_particles(scene, params)
    dx, h = params.dx, params.h
    water = (ps.kind == FLUID) & (ps.phase == 0)
    air = (ps.kind == FLUID) & (ps.phase == 1)
    xw, xa = ps.x[water], ps.x[air]
    # no overlap: air at least one spacing from water and from other air
    d_aw = np.sqrt(((xa[:, None, :] - xw[None, :, :]) ** 2).sum(-1))
    assert d_aw.min() > dx * (1 - 1e-9)
    d_aa = np.sqrt(((xa[:, None, :] - xa[None, :, :]) ** 2).sum(-1)) + np.eye(len(xa)) * 1e9
    assert d_aa.min() > dx * (1 - 1e-9)
    # the band: every lattice node within band_h * h of the water (and allowed) holds air
    band = scene.air.band_h * h
    lo = np.asarray(scene.fluids[0].min)
    n = int(np.ceil(0.584 / dx)) + 2
    g = lo[0] + (np.arange(-2, n) + 0.5) * dx
    nodes = np.stack([m.ravel() for m in np.meshgrid(g, g, indexing="ij")], axis=1)
    inside = np.all((nodes >= 0) & (nodes <= 0.584), axis=1)
    solids = solids_of(scene, params)
    free = np.min([s.sdf(nodes) for s in solids], axis=0) >= 0.5 * dx * (1 - 1e-6)
    d = np.sqrt(((nodes[:, None, :] - xw[None, :, :]) ** 2).sum(-1)).min(axis=1)
    in_band = (d > 0.5 * dx) & (d <= band + 0.5 * dx + 1e-9) & inside & free
    floor = scene.air.boxes[0]
    in_floor = np.all((nodes >= floor.min) & (nodes <= np.add(floor.min, floor.size)), axis=1) & free & (d > 0.5 * dx)
    expected = nodes[in_band | in_floor]
    got = {tuple(np.round(p / dx, 6)) for p in xa}
    want = {tuple(np.round(p / dx, 6)) for p in expected}
    assert got == want
    # never inside solids or outside the domain
    assert np.min([s.sdf(xa) for s in solids], axis=0).min() >= 0.5 * dx * (1 - 1e-6)
    assert np.all((xa >= 0) & (xa <= 0.584))


@pytest.mark.parametrize("shift", [0.0, -2.5e-5, -1.0e-5])
def test_air_band_reaches_across_a_periodic_seam(shift):
    """Water against the max face of a periodic axis (the two-phase Couette channel, x of period 10 dx): its band
    goes on at the min face, and the water's distance counts across the seam, with the re-entry's shift too (one
    of a whole dx, and one of 0.4 dx, which puts the wrapped air off the lattice: then no two air particles closer
    than dx/2)."""
    sets = ["fluids=[{phase: water, min: [1.5e-4, 0.0], size: [1.0e-4, 2.5e-4]}]", "air={phase: air, band_m: 5.0e-5}",
            f"domain.periodic=[{{axis: x, shift: [0.0, {shift}]}}]"]
    scene = load_scene(CONFIGS / "couette_two_phase.yaml", sets)
    params = derive(scene)
    ps = build_particles(scene, params)
    dx, L, band = params.dx, 2.5e-4, 5.0e-5
    xw = ps.x[(ps.kind == FLUID) & (ps.phase == 0)]
    xa = ps.x[(ps.kind == FLUID) & (ps.phase == 1)]
    images = np.concatenate([xw + k * np.array([L, -shift]) for k in (-1, 0, 1)])
    def dist(p, q):
        return np.sqrt(((p[:, None] - q[None]) ** 2).sum(-1)).min(axis=1)

    assert dist(xa, images).min() > 0.5 * dx and np.all((xa[:, 1] >= 0.5 * dx * (1 - 1e-6)) & (xa[:, 0] < L))
    assert np.all(dist(xa, images) <= band + 0.5 * dx * (1 + 1e-6))
    d_aa = np.sqrt(((xa[:, None] - xa[None]) ** 2).sum(-1)) + np.eye(len(xa))
    assert d_aa.min() > 0.5 * dx
    nodes = np.stack([m.ravel() for m in np.meshgrid((np.arange(10) + 0.5) * dx, (np.arange(40) + 0.5) * dx,
                                                     indexing="ij")], axis=1)
    d = dist(nodes, images)
    want = nodes[(d > 0.5 * dx) & (d <= band + 0.5 * dx * (1 + 1e-6))]
    assert np.any(want[:, 0] < 2 * dx)  # the band across the seam, on the min side
    if shift / dx == round(shift / dx):  # on the lattice: every band node, nothing else
        key = lambda p: {tuple(k) for k in np.round(p / dx - 0.5).astype(int)}  # noqa: E731
        assert key(xa) == key(want)
    else:  # every band node has air within 0.6 dx, its own or a wrapped one (0.4 dx off the lattice)
        assert dist(want, xa).max() <= 0.6 * dx * (1 + 1e-6)


def test_air_is_seeded_in_the_inflow_and_outflow_regions_of_the_first_stage():
    """A stepped channel's column of water lies upstream of the main region (between the inflow and the
    first riser) and its last cavity inside the outflow region: the band around the column and the
    cavity's box are air, bounded by the first stage's domain (main region, inflow and outflow), not
    by the main region alone."""
    from sph_taichi.state import OUTFLOW

    scene = load_scene(CONFIGS / "stepped_channel_d080.yaml", ["numerics.dx=0.0125"])
    params = derive(scene)
    ps = build_particles(scene, params)
    dx, band = params.dx, scene.air.band_h * params.h
    air = ps.phase == 1
    xa = ps.x[air & (ps.kind == FLUID)]
    col = scene.fluids[0]
    top = col.min[1] + col.size[1]
    # the band above the column, upstream of the main region: every node within the band's height
    above = xa[(xa[:, 0] > col.min[0]) & (xa[:, 0] < 0.0) & (xa[:, 1] > top)]
    xs = col.min[0] + (np.arange(int(round(col.size[0] / dx))) + 0.5) * dx
    assert len(above) >= len(xs) * int(band // dx)
    assert np.all(above[:, 1] <= top + band + dx)
    # cavity 3 (in the outflow region) holds air; it starts as outflow there
    cav = scene.air.boxes[2]
    lo, hi = np.asarray(cav.min), np.add(cav.min, cav.size)
    in_cav = np.all((ps.x >= lo) & (ps.x <= hi), axis=1) & air
    assert in_cav.sum() >= 0.5 * np.prod(np.asarray(cav.size) / dx)
    assert np.all(ps.kind[in_cav] == OUTFLOW)
    # none outside the first stage's domain
    xall = ps.x[air]
    assert np.all((xall >= np.asarray(params.domain_lo) - 1e-12) & (xall <= np.asarray(params.domain_hi) + 1e-12))


def test_no_air_is_seeded_in_an_inflow_region_without_air_rows():
    """With boundaries.inflow.air_phase null the inflow region holds its water rows only: the nodes above the
    depth stay empty, and the band around the column stops at the region's edge (air seeded there would be free
    fluid over the prescribed rows, which the inflow neither injects nor sets)."""
    from sph_taichi.state import INFLOW

    scene = load_scene(CONFIGS / "stepped_channel_d080.yaml",
                       ["numerics.dx=0.0125", "boundaries.inflow.air_phase=null"])
    params = derive(scene)
    ps = build_particles(scene, params)
    lo, hi = np.asarray(params.inflow["lo"]), np.asarray(params.inflow["hi"])
    inside = np.all((ps.x >= lo) & (ps.x <= hi), axis=1)
    assert inside.sum() > 0 and np.all(ps.kind[inside] == INFLOW)
    assert np.all(ps.phase[inside] == 0)
    # the band still surrounds the column just downstream of the region
    air = (ps.phase == 1) & (ps.kind == FLUID)
    assert np.any(air & (ps.x[:, 0] > hi[0]) & (ps.x[:, 0] < hi[0] + 3 * params.dx))


def test_the_sound_speed_follows_the_water_column_not_the_air_above_it():
    """Without u_ref, c0 = c0_factor sqrt(2 |g| H) with H the height of the liquids' blocks: the 0.2 m water
    layer of the two-layer tank, not the 0.4 m of water and air; with a second liquid above it, both."""
    cfg = yaml.safe_load((CONFIGS / "two_layer.yaml").read_text())
    cfg["numerics"]["u_ref"] = None
    params = derive(scene_from_dict(cfg))
    g = float(np.linalg.norm(cfg["gravity"]))
    assert params.c0 == pytest.approx(10.0 * np.sqrt(2.0 * g * 0.2), rel=1e-12)
    for rho0 in (1000.0, 999.0, 800.0):  # two liquids (oil over water): both layers make the column
        cfg["phases"][1]["rho0"] = rho0
        assert derive(scene_from_dict(cfg)).c0 == pytest.approx(10.0 * np.sqrt(2.0 * g * 0.4), rel=1e-12)
    cfg["phases"][1]["rho0"] = 99.0  # below a tenth of the water's: light, left out
    assert derive(scene_from_dict(cfg)).c0 == pytest.approx(10.0 * np.sqrt(2.0 * g * 0.2), rel=1e-12)


def test_two_layer_tank_at_1000_to_1_stays_flat_and_quiet(ti32):
    """configs/two_layer.yaml at 20 particles over each layer for 0.5 s: the interface height
    (highest water particle in bins of 2 dx) spreads less than half a spacing, the largest speed
    stays below 1 % of c0, no particle crosses the interface, phase masses are exact."""
    scene = load_scene(CONFIGS / "two_layer.yaml", ["numerics.dx=0.01", "numerics.t_end=0.5",
                                                    "output.interval=0.1"])
    checks = []

    def observe(sim, snap):
        _, tops = interface_heights(snap, sim.params.dx, heavy=0, x_range=(0.0, 0.4))
        speed = np.linalg.norm(snap["v"][snap["kind"] == 0], axis=1).max()
        checks.append((tops.max() - tops.min(), speed, mixed_particles(snap, 0.2, sim.params.dx)))

    sim = Simulation(scene)
    summary = sim.run(progress=False, observers=(observe,))
    assert summary["status"] == "ok"
    dx, c0 = sim.params.dx, sim.params.c0
    assert max(c[0] for c in checks) < 0.5 * dx
    assert max(c[1] for c in checks) < 0.01 * c0
    assert max(c[2] for c in checks) == 0
    assert all(m["exact"] for m in summary["final"]["mass"].values())


def test_rayleigh_taylor_heavy_fluid_falls_and_the_light_rises_losing_energy(ti32):
    """configs/rayleigh_taylor.yaml at dx = 0.05 to t = 1: the heavy fluid's spike at x = 1/4 falls and the
    light fluid's bubble at x = 3/4 rises, by about a spacing each (0.048 and 0.051 measured at dx = 0.05;
    with the densities swapped both move the other way, by 0.052); the potential energy falls, partly into
    kinetic energy, and with the viscosity at Re = 420 their sum does not rise. Masses are exact in the closed
    box."""
    scene = load_scene(CONFIGS / "rayleigh_taylor.yaml", ["numerics.dx=0.05", "numerics.t_end=1.0",
                                                          "output.interval=0.5"])
    sim = Simulation(scene)

    def measure(snap):
        f = snap["kind"] == FLUID
        x, v, ph = snap["x"][f], snap["v"][f], snap["phase"][f]
        m = np.array([p.mass for p in sim.params.phases])[ph]
        g = -sim.params.gravity[1]
        pe, ke = float(np.sum(m * g * x[:, 1])), float(0.5 * np.sum(m * (v ** 2).sum(axis=1)))
        # the tips as the mean of the 4 lowest (highest) in a band 4 columns wide, not one particle that strays
        spike = np.sort(x[(ph == 0) & (np.abs(x[:, 0] - 0.25) < 0.1), 1])[:4].mean()
        bubble = np.sort(x[(ph == 1) & (np.abs(x[:, 0] - 0.75) < 0.1), 1])[-4:].mean()
        return pe, ke, spike, bubble

    pe0, ke0, spike0, bubble0 = measure(sim.snapshot())
    summary = sim.run(progress=False)
    assert summary["status"] == "ok"
    pe1, ke1, spike1, bubble1 = measure(sim.snapshot())
    dx = sim.params.dx
    assert spike0 - spike1 > 0.5 * dx
    assert bubble1 - bubble0 > 0.5 * dx
    assert pe1 < pe0 - 0.002          # 0.005 measured
    assert ke1 > 0.0005               # 0.0018 measured
    assert pe1 + ke1 < pe0 + ke0
    assert all(m["exact"] for m in summary["final"]["mass"].values())


FORMS = [
    {"momentum": "paper", "continuity": "eq6"},
    {"momentum": "paper", "continuity": "eq6", "mass_modification": "cross"},
    {"momentum": "textbook", "continuity": "eq5"},
    {"momentum": "volume", "continuity": "volume"},
    {"momentum": "hu_adams", "mass_modification": "light", "density_diffusion": 0.1},
    {"momentum": "paper", "background_pressure": 10.0, "sgs": {"enabled": True}},
    {"momentum": "textbook", "kernel": "wendland_c2", "artificial_viscosity": 0.0},
]


WATER_LAYER = {"phase": "water", "min": [0, 0], "size": [0.2, 0.1]}
AIR_LAYER = {"phase": "air", "min": [0, 0.1], "size": [0.2, 0.1]}


def small_tank(air_rho0: float, air_mu: float, numerics: dict, fluids=(WATER_LAYER, AIR_LAYER), air=None,
               runtime=None):
    """A closed 0.2 m x 0.2 m tank half full of water, with air as a block over it or as an air band."""
    scene = {
        "dim": 2, "domain": {"min": [0, 0], "max": [0.2, 0.2]}, "gravity": [0, -9.81],
        "phases": [{"name": "water", "rho0": 1000.0, "mu": 1e-3}, {"name": "air", "rho0": air_rho0, "mu": air_mu}],
        "solids": [{"type": "tank", "min": [0, 0], "size": [0.2, 0.2]}],
        "fluids": list(fluids), "numerics": numerics, "runtime": runtime or {},
    }
    if air is not None:
        scene["air"] = air
    return scene_from_dict(scene)


@pytest.mark.parametrize("form", FORMS, ids=lambda f: ",".join(f"{k}={v}" for k, v in f.items()))
def test_each_formulation_compiles_and_steps(ti32, form):
    """A small two-phase tank (ratio 10, so that every form survives a few steps)."""
    numerics = {"dx": 0.02, "t_end": 1.0, "u_ref": 1.4, "max_steps": 5, **form}
    sim = Simulation(small_tank(100.0, 1e-4, numerics))
    for key, value in form.items():  # each option reached the solver's parameters
        assert getattr(sim.params, key) == (value["enabled"] if key == "sgs" else value), key
    summary = sim.run(progress=False)
    assert summary["status"] == "ok" and summary["steps"] == 5
    assert np.isfinite(summary["final"]["max_speed"])
    assert summary["final"]["max_density_error"] < 0.05  # five steps from rest stay near rho0


@pytest.mark.parametrize("walk", ["gather", "once"])
def test_deleted_light_particles_are_counted_by_reason(ti32, walk):
    """Air particles faster than c0, deep in the lid's wall layer and beyond the domain's margin are
    deleted and counted as `speed`, `wall` and `domain`; the water is untouched. Either momentum walk
    (the pair-once walk writes the wall fraction from both ends of a pair)."""
    from sph_taichi.params import derive
    from sph_taichi.state import FLUID

    scene = small_tank(1.0, 1.8e-5, {"dx": 0.01, "t_end": 1.0, "u_ref": 1.4, "max_steps": 2, "momentum": "hu_adams",
                                      "mass_modification": "light", "guard": {"remove_escaped": ["air"]}},
                       runtime={"pair_walk": walk})
    params = derive(scene)
    particles = build_particles(scene, params)
    air = np.flatnonzero((particles.kind == FLUID) & (particles.phase == 1))
    top = air[np.argsort(particles.x[air, 1])][-5:]       # the top row, under the lid
    particles.v[top[0]] = [0.0, -2.0 * params.c0]           # faster than sound, downwards
    particles.x[top[1]] = [particles.x[top[1], 0], 0.2 + 1.0 * params.dx]  # inside the lid's wall layer
    particles.x[top[2]] = [particles.x[top[2], 0], 0.2 + 5.0 * params.dx]  # beyond the walls and the margin of h
    sim = Simulation(scene, params, particles)
    assert sim.solver.pair_once == (walk == "once")
    summary = sim.run(progress=False)
    assert summary["status"] == "ok"
    assert summary["removed"] == {"air": {"wall": 1, "domain": 1, "density": 0, "speed": 1, "far": 0}}
    assert summary["final"]["mass"]["water"]["exact"]
    assert summary["final"]["mass"]["air"]["final"] == pytest.approx((air.size - 3) * params.phases[1].mass)


def test_a_deleted_particle_does_not_set_the_viscous_step_limit(ti32):
    """An air particle thrown out of the tank with its density stretched to 1e-6 kg/m^3 is deleted by the guard
    in the step that finds it; the largest mu/rho that limits the next step is that of the particles still
    there (it was the deleted one's 18 m^2/s, a step 56 times too short)."""
    scene = load_scene(CONFIGS / "two_layer.yaml", ["numerics.dx=0.02", "numerics.guard.remove_escaped=[air]"])
    sim = Simulation(scene)
    solver, st = sim.solver, sim.solver.state
    n = st.n_active
    x, rho = st.x.to_numpy(), st.rho.to_numpy()
    phase, kind = st.phase.to_numpy()[:n], st.kind.to_numpy()[:n]
    k = int(np.flatnonzero((phase == 1) & (kind == FLUID))[-1])
    x[k], rho[k] = [0.2, 5.0], 1e-6
    st.x.from_numpy(x)
    st.rho.from_numpy(rho)
    solver.step(solver.next_dt()[0])
    assert solver.removed_why.to_numpy()[1].sum() == 1  # the air particle, deleted
    kind, rho, phase = st.kind.to_numpy()[:n], st.rho.to_numpy()[:n], st.phase.to_numpy()[:n]
    living = kind == FLUID
    mu = np.array([ph.mu for ph in sim.params.phases])[phase]
    assert (kind == REMOVED).sum() == 1  # marked in this step, dropped at the next binning
    assert solver.last_stats["numax"] == pytest.approx(float((mu[living] / rho[living]).max()), rel=1e-5)
    assert solver.next_dt()[1] != "viscous"


def test_pair_once_walk_sums_the_wall_fraction_from_both_ends(ti64):
    """remove_escaped decides on sum_walls V W_ab of each fluid particle; the pair-once walk adds a
    wall's part from whichever end of the pair its strip visits. After the initial momentum walk the
    sums equal a brute-force sum over the wall particles, with the air jittered so that the pairs
    come in every direction."""
    from sph_taichi.physics.kernels import get_kernel
    from sph_taichi.state import WALL

    scene = small_tank(1.0, 1.8e-5, {"dx": 0.01, "t_end": 1.0, "u_ref": 1.4, "momentum": "hu_adams",
                                      "precision": "f64", "guard": {"remove_escaped": ["air"]}},
                       runtime={"pair_walk": "once"})
    params = derive(scene)
    particles = build_particles(scene, params)
    rng = np.random.default_rng(2)
    fluid = particles.kind == FLUID
    particles.x[fluid] += rng.uniform(-0.3, 0.3, (fluid.sum(), 2)) * params.dx
    sim = Simulation(scene, params, particles)
    assert sim.solver.pair_once and sim.solver.wall_frac is not None
    st = sim.solver.state
    n = st.n_active
    x, kind = st.x.to_numpy()[:n], st.kind.to_numpy()[:n]
    got = sim.solver.wall_frac.to_numpy()[:n]
    walls = x[kind == WALL]
    kern = get_kernel(params.kernel)
    h = params.h
    moving = np.flatnonzero(kind == FLUID)
    d = np.linalg.norm(x[moving, None, :] - walls[None, :, :], axis=-1)
    want = (params.volume * params.kernel_alpha * np.where(d < 2 * h, kern.f_np(np.minimum(d / h, 2.0)), 0.0)).sum(1)
    assert want.max() > 0.3  # particles next to the walls, with wall neighbours on several sides
    np.testing.assert_allclose(got[moving], want, rtol=1e-10, atol=1e-12)


def refill_tank(every, **air):
    return small_tank(1.0, 1.8e-5, {"dx": 0.01, "t_end": 1.0, "u_ref": 1.4, "max_steps": 2, "momentum": "hu_adams",
                                     "mass_modification": "light", "density_diffusion": 0.1,
                                     "guard": {"remove_escaped": ["air"]}},
                      fluids=(WATER_LAYER,), air={"phase": "air", "band_h": 1.0, "refill_every": every, **air})


def holed_tank_after_one_step(jitter=False, slot=False, **air):
    """The refill tank with a 3 x 3 hole in the water (centre 0.105, 0.055; 0.03 m below the air band), run
    one step: the simulation and its snapshot before the step. jitter: the water in 0.13 < x < 0.19,
    0.01 < y < 0.08 moved by up to a dx along each axis, a disordered but full region. slot: also a slot three
    particles wide from y = 0.04 up through the surface at x = 0.045, a void open to the air above."""
    from sph_taichi.scene.build import ParticleSet

    scene = refill_tank(1, **air)
    params = derive(scene)
    particles = build_particles(scene, params)
    water = (particles.kind == FLUID) & (particles.phase == 0)
    hole = water & (np.abs(particles.x[:, 0] - 0.105) < 0.016) & (np.abs(particles.x[:, 1] - 0.055) < 0.016)
    assert hole.sum() == 9
    if slot:
        hole |= water & (np.abs(particles.x[:, 0] - 0.045) < 0.016) & (particles.x[:, 1] > 0.04)
    if jitter:
        x = particles.x
        box = water & (x[:, 0] > 0.13) & (x[:, 0] < 0.19) & (x[:, 1] > 0.01) & (x[:, 1] < 0.08)
        x[box] += np.random.default_rng(2).uniform(-1.0, 1.0, (box.sum(), 2)) * params.dx
    keys = ("x", "v", "rho", "phase", "kind", "slip", "id")
    particles = ParticleSet(**{k: getattr(particles, k)[~hole] for k in keys})
    sim = Simulation(scene, params, particles)
    before = sim.snapshot()
    sim.solver.step(sim.solver.next_dt()[0])
    return sim, before


def test_air_refill_fills_voids_and_the_band_and_nothing_else(ti32):
    """A 3 x 3 hole in the water and a band one h thick: the refill puts air on the hole's nodes and
    on the free nodes within 2h of the water, at least 0.9 dx from every particle, with new unique
    ids, compact arrays, and counts that match the diagnostics; a second run repeats it exactly."""
    from scipy.spatial import cKDTree

    sim, before = holed_tank_after_one_step()
    snap = sim.snapshot()
    dx, h = sim.params.dx, sim.params.h
    assert sim.solver.state.n_active == len(snap["x"])  # compact: the active range holds them all
    assert len(np.unique(snap["id"])) == len(snap["id"])
    new = ~np.isin(snap["id"], before["id"])
    assert new.sum() == sim.solver.added == sim.counters()["added"] > 0
    assert np.all(snap["phase"][new] == 1) and np.all(snap["kind"][new] == FLUID)
    assert snap["id"][new].min() > before["id"].max()
    # the hole is filled: its 9 nodes carry air now
    xn = snap["x"][new]
    in_hole = (np.abs(xn[:, 0] - 0.105) < 0.016) & (np.abs(xn[:, 1] - 0.055) < 0.016)
    assert in_hole.sum() == 9
    # every new particle had water within 2h and no particle closer than 0.9 dx when it was placed
    old = cKDTree(before["x"])
    assert old.query(xn)[0].min() >= 0.9 * dx * (1 - 1e-5)
    water = cKDTree(before["x"][(before["kind"] == FLUID) & (before["phase"] == 0)])
    assert water.query(xn)[0].max() < 2 * h
    # nothing on top of a wall or outside the tank
    assert np.all((xn > 0) & (xn < 0.2))
    assert len(np.unique(np.round(xn / dx, 3), axis=0)) == len(xn)
    # determinism: the same particles in the same order
    sim2, _ = holed_tank_after_one_step()
    snap2 = sim2.snapshot()
    assert np.array_equal(snap["id"], snap2["id"]) and np.array_equal(snap["x"], snap2["x"])


def test_air_refill_max_fill_keeps_air_out_of_disordered_water_and_fills_the_hole(ti32):
    """air.refill_max_fill 0.5: of the nodes the plain refill fills, exactly those whose support the other
    particles (walls included) fill less than half, sum_b V_b W, computed here from the particles as they
    were when the refill ran; that keeps the 3 x 3 hole and drops the nodes inside a jittered region of the
    water, which the plain refill fills though the particles fill more than half of their supports. The sum
    at the hole's centre is checked against the lattice's own (textbook cubic spline, h = 1.3 dx)."""
    from sph_taichi.physics.kernels import get_kernel

    def new_positions(**air):
        sim, before = holed_tank_after_one_step(jitter=True, **air)
        snap = sim.snapshot()
        new = ~np.isin(snap["id"], before["id"])
        return sim, {k: v[~new] for k, v in snap.items() if len(v) == len(new)}, snap["x"][new]

    def in_box(x, lo, hi):
        return np.all((x > lo) & (x < hi), axis=1)

    _, _, every = new_positions()
    sim, old, few = new_positions(refill_max_fill=0.5)
    p = sim.params
    jittered = in_box(every, (0.135, 0.015), (0.185, 0.075))
    assert jittered.sum() >= 2  # the plain refill puts air into the full, disordered water
    vol = np.where(old["kind"] == FLUID, np.array([ph.mass for ph in p.phases])[old["phase"]] / old["rho"],
                   p.volume)
    d = np.linalg.norm(every[:, None, :] - old["x"][None, :, :], axis=-1)
    kern = get_kernel(p.kernel)
    fill = (vol * p.kernel_alpha * np.where(d < 2 * p.h, kern.f_np(np.minimum(d / p.h, 2.0)), 0.0)).sum(1)
    np.testing.assert_array_equal(few, every[fill < 0.5])
    # the hole's centre: the lattice nodes 2 dx (4) and sqrt(5) dx (8) away are the only ones within 2h
    w = [10.0 / (7.0 * np.pi * p.h ** 2) * 0.25 * (2.0 - q) ** 3 for q in (2.0 / 1.3, 5 ** 0.5 / 1.3)]
    centre = np.flatnonzero(np.all(np.abs(every - (0.105, 0.055)) < 1e-6, axis=1))
    assert len(centre) == 1
    np.testing.assert_allclose(fill[centre[0]], p.dx ** 2 * (4 * w[0] + 8 * w[1]), rtol=0.02)
    assert np.all(fill[jittered] >= 0.5)
    assert in_box(few, (0.089, 0.039), (0.121, 0.071)).sum() == 9  # the hole
    assert sim.solver.added == len(few)


def test_air_refill_open_leaves_the_enclosed_hole_and_fills_the_slot_open_to_the_air(ti32):
    """air.refill_open: of the nodes the refill with refill_max_fill 0.5 fills, all but the 3 x 3 hole that
    water encloses on every side; a slot of the same width open to the air above is filled down to its bottom,
    since its nodes connect, through nodes filled less than half by water and walls, to nodes with neither
    within 2h. Each node's state (open, path, blocked) is checked against the same sums computed here."""
    from sph_taichi.physics.kernels import get_kernel

    def new_positions(**air):
        sim, before = holed_tank_after_one_step(slot=True, refill_max_fill=0.5, **air)
        snap = sim.snapshot()
        return sim, before, {tuple(np.round(v, 6)) for v in snap["x"][~np.isin(snap["id"], before["id"])]}

    _, _, closed = new_positions()
    sim, before, opened = new_positions(refill_open=True)
    hole = {v for v in closed if abs(v[0] - 0.105) < 0.016 and abs(v[1] - 0.055) < 0.016}
    in_slot = {v for v in closed if abs(v[0] - 0.045) < 0.016 and 0.04 < v[1] < 0.1}
    assert len(hole) == 9 and len(in_slot) == 3 * 6  # the refill without refill_open fills both
    assert opened == closed - hole
    assert sim.solver.added == len(opened)
    # the node states from the particles before the step (water and walls only)
    p, sol = sim.params, sim.solver
    heavy = (before["kind"] != FLUID) | (before["phase"] != sol.refill_phase)
    xb = before["x"][heavy]
    vol = np.where(before["kind"][heavy] == FLUID, p.phases[0].mass / before["rho"][heavy], p.volume)
    shape = sol.node_shape
    nodes = np.stack(np.meshgrid(*[sol.node_lo[a] + (np.arange(shape[a]) + 0.5) * p.dx for a in range(2)],
                                 indexing="ij"), axis=-1).reshape(-1, 2)
    d = np.linalg.norm(nodes[:, None, :] - xb[None, :, :], axis=-1)
    kern = get_kernel(p.kernel)
    fill = (vol * p.kernel_alpha * np.where(d < 2 * p.h, kern.f_np(np.minimum(d / p.h, 2.0)), 0.0)).sum(1)
    state = sol.node_state.to_numpy().reshape(-1)
    seed = (d < 2 * p.h).sum(1) == 0
    assert np.all(state[seed] == 2) and np.all(state[~seed & (fill >= 0.5 * (1 + 1e-4))] == 0)
    centre = np.flatnonzero(np.all(np.abs(nodes - (0.105, 0.055)) < 1e-6, axis=1))[0]
    assert state[centre] == 1  # the enclosed hole: a path that reaches no open node
    bottom = np.flatnonzero(np.all(np.abs(nodes - (0.045, 0.045)) < 1e-6, axis=1))[0]
    assert state[bottom] == 2 and fill[bottom] > 0.05  # the slot's bottom: reached through the slot


def test_air_refill_is_counted_in_the_diagnostics_and_off_by_default(ti32):
    """The refill tank run a step at a time through the time loop, a refill after each step; between the two
    steps four of the air particles that the first refill added are deleted, so that the second refill has
    nodes to fill again. added_air in the diagnostics is the number of new ids seen after either step (each
    an air particle), counted against the ids of the start."""
    sim = Simulation(refill_tank(1))
    start = sim.snapshot()
    new_ids = []
    for steps in (1, 2):
        summary = sim.run(progress=False, max_steps=steps)
        assert summary["status"] == "ok" and summary["steps"] == steps
        snap = sim.snapshot()
        new = ~np.isin(snap["id"], start["id"])
        assert np.all(snap["phase"][new] == 1) and np.all(snap["kind"][new] == FLUID)
        new_ids.append(snap["id"][new])
        if steps == 1:
            st = sim.solver.state
            ids = st.id.to_numpy()[: st.n_active]
            for i in np.flatnonzero(np.isin(ids, new_ids[0][:4])):
                st.kind[int(i)] = REMOVED  # the next binning drops them
    assert len(new_ids[0]) > 0 and not np.any(np.isin(new_ids[0][:4], new_ids[1]))
    assert len(np.setdiff1d(new_ids[1], new_ids[0])) > 0  # the second refill added air too
    row = sim.diagnostics(snap, 0.0)
    assert row["added_air"] == len(np.union1d(*new_ids))
    assert "added_air" not in Simulation(refill_tank(None)).diagnostics(sim.snapshot(), 0.0)


def test_far_air_is_pruned_and_counted_and_air_near_water_is_kept(ti32):
    """Water under a 0.1 m air layer, air.prune_every = 1 with prune_beyond_h = 2: after one step
    no air particle within 2h of the water is gone, none is left beyond the cells' reach (two
    cell diagonals), the deletions are counted as `far` in the summary and the diagnostics, and
    the water is untouched."""
    from scipy.spatial import cKDTree

    numerics = {"dx": 0.01, "t_end": 1.0, "u_ref": 1.4, "max_steps": 1, "momentum": "hu_adams",
                "mass_modification": "light"}
    scene = small_tank(1.0, 1.8e-5, numerics, fluids=(WATER_LAYER,),
                       air={"phase": "air", "band_h": 0,
                            "boxes": [{"min": AIR_LAYER["min"], "size": AIR_LAYER["size"]}],
                            "prune_every": 1, "prune_beyond_h": 2.0})
    sim = Simulation(scene)
    before = sim.snapshot()
    summary = sim.run(progress=False)
    after = sim.snapshot()
    h = sim.params.h
    air0 = (before["kind"] == FLUID) & (before["phase"] == 1)
    water0 = (before["kind"] == FLUID) & (before["phase"] == 0)
    dist = cKDTree(before["x"][water0]).query(before["x"][air0])[0]
    kept = np.isin(before["id"][air0], after["id"])
    assert kept.sum() > 0 and (~kept).sum() > 0
    assert np.all(kept[dist < 2.0 * h])                      # nothing near the water is deleted
    cell = min(sim.solver.grid_spec.cell_size)
    assert dist[kept].max() < (sim.solver.prune_cells + 1) * cell * np.sqrt(2)  # nothing far is kept
    removed = int((~kept).sum())
    assert summary["removed"]["air"] == {"wall": 0, "domain": 0, "density": 0, "speed": 0, "far": removed}
    assert sim.diagnostics(after, 0.0)["removed_air"] == removed
    assert summary["final"]["mass"]["water"]["exact"]
    assert summary["final"]["mass"]["air"]["final"] == pytest.approx((air0.sum() - removed) * sim.params.phases[1].mass)


def test_far_air_pruning_sees_water_across_a_periodic_seam(ti32):
    """Water next to the max face of a periodic axis: the air just across the seam (next to the
    min face) is near it and stays; air in the middle of the period is far and goes."""
    data = {"dim": 2, "domain": {"min": [0, 0], "max": [0.4, 0.1], "periodic": [{"axis": "x"}]},
            "gravity": [0, 0],
            "phases": [{"name": "water", "rho0": 1000.0, "mu": 1e-3}, {"name": "air", "rho0": 1.0, "mu": 1.8e-5}],
            "fluids": [{"phase": "water", "min": [0.36, 0.0], "size": [0.04, 0.1]}],
            "air": {"phase": "air", "band_h": 0, "prune_every": 1, "prune_beyond_h": 2.0,
                    "boxes": [{"min": [0.0, 0.0], "size": [0.02, 0.1]}, {"min": [0.16, 0.0], "size": [0.06, 0.1]}]},
            "numerics": {"dx": 0.01, "t_end": 1.0, "u_ref": 1.0, "max_steps": 1, "momentum": "hu_adams",
                         "mass_modification": "light"}}
    sim = Simulation(scene_from_dict(data))
    before = sim.snapshot()
    summary = sim.run(progress=False)
    after = sim.snapshot()
    air = (before["kind"] == FLUID) & (before["phase"] == 1)
    x = before["x"][air, 0]
    kept = np.isin(before["id"][air], after["id"])
    assert np.all(kept[x < 0.02]) and np.any(x < 0.02)      # across the seam from the water
    assert not np.any(kept[(x > 0.16) & (x < 0.22)])         # 0.14 m (> 10 h) from it either way
    assert summary["removed"]["air"]["far"] == int((~kept).sum()) > 0


def test_far_air_pruning_is_refused_across_a_shifted_periodic_axis():
    from sph_taichi.config.loader import ConfigError

    data = {"dim": 2, "domain": {"min": [0, 0], "max": [0.4, 0.2], "periodic": [{"axis": "x", "shift": [0, -0.05]}]},
            "gravity": [0, -9.81],
            "phases": [{"name": "water", "rho0": 1000.0, "mu": 1e-3}, {"name": "air", "rho0": 1.0, "mu": 1.8e-5}],
            "fluids": [WATER_LAYER], "air": {"phase": "air", "band_h": 2, "prune_every": 10},
            "numerics": {"dx": 0.01, "t_end": 0.1, "u_ref": 1.0}}
    with pytest.raises(ConfigError, match=r"air.prune_every: far air is not pruned across a shifted periodic axis"):
        scene_from_dict(data)


def test_obstacle_scene_keeps_every_particle_with_the_wall_clearance(ti32):
    """The shipped two-phase obstacle scene, coarse (dx = 14.6 mm), to t = 0.6 s (the collapse, the
    impact on the obstacle and the far wall): without the clearance air is driven through the
    walls and leaves the tank; with it nothing is deleted, the contacts are counted, and both
    masses are exactly those of the start. Both outcomes held in all 12 variants that change only
    the rounding (fast math on / off, the two momentum walks, CFL 0.19 / 0.2 / 0.21; f32, 2026-12-17):
    without the clearance a particle left at t = 0.41 to 0.47 s, with it every run reached 0.6 s."""
    def run(clearance):
        scene = load_scene(CONFIGS / "dam_break_obstacle_two_phase.yaml",
                           ["numerics.dx=0.0146", "numerics.t_end=0.6", "output.interval=0.1",
                            f"numerics.wall_clearance={clearance}"])
        assert not scene.numerics.guard.remove_escaped
        sim = Simulation(scene)
        return sim, sim.solver.state.n_active, sim.run(progress=False)

    shipped = load_scene(CONFIGS / "dam_break_obstacle_two_phase.yaml").numerics.wall_clearance
    assert shipped > 0
    _, _, without = run(0.0)
    assert without["status"] == "unstable" and "left the domain" in without["unstable"]["reason"]
    sim, n0, summary = run(shipped)
    assert summary["status"] == "ok" and summary["t"] == pytest.approx(0.6)
    assert "removed" not in summary
    assert sim.solver.state.n_active == n0
    assert summary["final"]["mass"]["water"]["exact"] and summary["final"]["mass"]["air"]["exact"]
    assert summary["wall_contacts"]["air"] > 0

"""The short-range wall force (numerics.wall_repulsion): its size, its reach, and that it stops a
particle the wall pressure lets through."""
import numpy as np
import pytest

from sph_taichi.config import scene_from_dict
from sph_taichi.params import derive
from sph_taichi.scene.build import build_particles
from sph_taichi.simulation import Simulation
from sph_taichi.state import FLUID, WALL


def tank(reach: float, gravity=(0.0, 0.0), water=((0.04, 0.04), (0.08, 0.08))):
    return scene_from_dict({
        "dim": 2, "domain": {"min": [0, 0], "max": [0.16, 0.16]}, "gravity": list(gravity),
        "phases": [{"name": "water", "rho0": 1000.0, "mu": 1e-3}],
        "solids": [{"type": "tank", "min": [0, 0], "size": [0.16, 0.16]}],
        "fluids": [{"phase": "water", "min": list(water[0]), "size": list(water[1])}],
        "numerics": {"dx": 0.01, "t_end": 1.0, "u_ref": 1.0, "precision": "f64", "artificial_viscosity": 0.0,
                     "wall_repulsion": reach},
    })


def accelerations(scene, move):
    """Accelerations of the initial state after `move` has edited the particle set."""
    params = derive(scene)
    particles = build_particles(scene, params)
    move(particles)
    sim = Simulation(scene, params, particles)
    snap = sim.snapshot()
    return snap, sim.solver.state.a.to_numpy()[:len(snap["x"])], params


def test_wall_force_is_monaghans_and_reaches_only_r0(ti64):
    dx = 0.01

    def move(p):
        i = np.flatnonzero(p.kind == FLUID)[0]
        p.x[i] = [0.055, 0.3 * dx]  # 0.8 dx above a wall particle of the first row (y = -dx/2)

    snap_off, a_off, _ = accelerations(tank(0.0), move)
    snap_on, a_on, params = accelerations(tank(0.9), move)
    fluid = np.flatnonzero(snap_on["kind"] == FLUID)
    order = np.argsort(snap_on["id"][fluid])
    ids = snap_on["id"][fluid][order]
    i = fluid[order][0]
    assert np.allclose(snap_on["x"][i], [0.055, 0.003])
    walls = snap_on["x"][snap_on["kind"] == WALL]
    r = snap_on["x"][i] - walls
    d = np.linalg.norm(r, axis=1)
    r0 = 0.9 * dx
    near = d < r0
    assert near.sum() >= 1
    q2 = (r0 / d[near]) ** 2
    D = (0.1 * params.c0) ** 2
    expected = ((D * (q2 * q2 - q2) / d[near] ** 2)[:, None] * r[near]).sum(axis=0)
    assert expected[1] > 0  # away from the floor
    # the same state with and without the force: the difference is the force alone
    fluid_off = np.flatnonzero(snap_off["kind"] == FLUID)
    j = fluid_off[np.argsort(snap_off["id"][fluid_off])][0]
    np.testing.assert_allclose(a_on[i] - a_off[j], expected, rtol=1e-9)
    # every other fluid particle is at least dx from the walls and feels nothing of it
    others_on = a_on[fluid[order][1:]]
    others_off = a_off[fluid_off[np.argsort(snap_off["id"][fluid_off])][1:]]
    assert ids.size == fluid_off.size
    np.testing.assert_array_equal(others_on, others_off)


def test_wall_force_pushes_a_particle_out_of_the_wall_layer(ti64):
    """A particle that has got halfway into the floor's first wall row (0.3 dx above its centres, at
    rest, rho0) is pushed back into the fluid region by the force; the wall pressure alone leaves it
    there, since the wall surrounds it on all sides."""
    dx = 0.01

    def highest(reach):
        scene = tank(reach, gravity=(0.0, -9.81), water=((0.07, 0.0), (0.01, 0.01)))
        params = derive(scene)
        particles = build_particles(scene, params)
        i = np.flatnonzero(particles.kind == FLUID)
        assert i.size == 1
        particles.x[i[0]] = [0.075, -0.2 * dx]
        sim = Simulation(scene, params, particles)
        top = -np.inf
        for _ in range(300):
            dt, _ = sim.solver.next_dt()
            sim.solver.step(dt)
            snap = sim.snapshot()
            top = max(top, snap["x"][snap["kind"] == FLUID][0][1])
        return top

    assert highest(0.5) > 0.5 * dx  # back at (or above) the first fluid row
    assert highest(0.0) < 0.0       # still inside the wall's face


# ---------------------------------------------------------------- wall clearance

def clearance_tank(clearance: float, water=((0.07, 0.0), (0.01, 0.01)), gravity=(0.0, -9.81), phases=None):
    return scene_from_dict({
        "dim": 2, "domain": {"min": [0, 0], "max": [0.16, 0.16]}, "gravity": list(gravity),
        "phases": phases or [{"name": "water", "rho0": 1000.0, "mu": 1e-3}],
        "solids": [{"type": "tank", "min": [0, 0], "size": [0.16, 0.16]},
                   {"type": "box", "min": [0.10, 0.0], "size": [0.04, 0.04]}],
        "fluids": [{"phase": "water", "min": list(water[0]), "size": list(water[1])}],
        "numerics": {"dx": 0.01, "t_end": 1.0, "u_ref": 1.0, "precision": "f64", "artificial_viscosity": 0.0,
                     "wall_clearance": clearance},
        # both runs in one walk (auto's choice depends on the backend): the off/on comparisons are to
        # the bit, and the two walks add the same sums in another order
        "runtime": {"pair_walk": "gather"},
    })


def test_wall_particles_know_their_depth_and_the_surface_normal():
    from sph_taichi.scene.build import solids_of, surface_frame

    scene = clearance_tank(0.25)
    params = derive(scene)
    p = build_particles(scene, params)
    wall = p.kind == WALL
    x, sd, n = p.x[wall], p.wall_sdf[wall], p.wall_normal[wall]
    dx = params.dx
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0)
    assert np.all(sd < 0) and np.isclose(sd.max(), -0.5 * dx)
    # the floor's first row, away from the corners and the box: depth dx/2, normal straight up
    row = (np.abs(x[:, 1] + 0.5 * dx) < 1e-9) & (x[:, 0] > 0.02) & (x[:, 0] < 0.09)
    assert row.sum() == 7
    np.testing.assert_allclose(sd[row], -0.5 * dx)
    np.testing.assert_allclose(n[row], [[0.0, 1.0]] * 7, atol=1e-9)
    # the box's top row: normal up; its left column: normal to -x; the top left corner: the bisector
    top = (np.abs(x[:, 1] - 0.035) < 1e-9) & (x[:, 0] > 0.11) & (x[:, 0] < 0.13)
    np.testing.assert_allclose(n[top], [[0.0, 1.0]] * top.sum(), atol=1e-9)
    assert top.sum() == 2
    corner = np.flatnonzero(np.all(np.abs(x - [0.105, 0.035]) < 1e-9, axis=1))
    assert corner.size == 1
    np.testing.assert_allclose(n[corner[0]], [-np.sqrt(0.5), np.sqrt(0.5)], atol=1e-6)
    # the tank's floor-wall corner, outside the inner box in both axes: the distance to the corner
    c = np.flatnonzero(np.all(np.abs(x - [-0.005, -0.005]) < 1e-9, axis=1))
    np.testing.assert_allclose(sd[c], -np.sqrt(0.5) * dx)
    # the stepped chute: distance to the profile, not to the polygon's underside
    stepped = scene_from_dict({
        "dim": 2, "domain": {"min": [-0.2, -0.3], "max": [0.4, 0.1]}, "gravity": [0.0, -9.81],
        "phases": [{"name": "water", "rho0": 1000.0, "mu": 1e-3}],
        "solids": [{"type": "steps", "origin": [0.0, 0.0], "step_height": 0.05, "step_length": 0.1,
                    "count": 2, "upstream": 0.1, "downstream": 0.1}],
        "fluids": [{"phase": "water", "min": [-0.1, 0.0], "size": [0.05, 0.05]}],
        "numerics": {"dx": 0.01, "t_end": 1.0, "u_ref": 1.0, "wall_clearance": 0.25},
    })
    sp = derive(stepped)
    ps = build_particles(stepped, sp)
    sw = ps.kind == WALL
    assert ps.wall_sdf[sw].min() > -sp.wall_thickness - 0.5 * sp.dx
    sd2, n2 = surface_frame(solids_of(stepped, sp), ps.x[sw], sp.dx)
    np.testing.assert_array_equal(sd2, ps.wall_sdf[sw])


def drop(clearance: float, y0: float, v0: float, steps: int = 1):
    """One water particle above the floor at (0.075, y0) moving down at v0."""
    scene = clearance_tank(clearance)
    params = derive(scene)
    particles = build_particles(scene, params)
    i = np.flatnonzero(particles.kind == FLUID)
    assert i.size == 1
    particles.x[i[0]] = [0.075, y0]
    particles.v[i[0]] = [0.0, v0]
    sim = Simulation(scene, params, particles)
    lowest = np.inf
    for _ in range(steps):
        dt, _ = sim.solver.next_dt()
        sim.solver.step(dt)
        snap = sim.snapshot()
        k = np.flatnonzero(snap["kind"] == FLUID)[0]
        lowest = min(lowest, snap["x"][k][1])
    return snap["x"][k], snap["v"][k], sim.counters()["contacts"], params


def test_clearance_moves_a_particle_back_to_d_min_and_stops_it_going_in(ti64):
    dx = 0.01
    # moving down 0.26 dx above the floor's surface (y = 0): after one step it would be below 0.25 dx
    x_on, v_on, contacts, params = drop(0.25, 0.26 * dx, -1.0)
    x_off, v_off, _, _ = drop(0.0, 0.26 * dx, -1.0)
    assert x_off[1] < 0.25 * dx and v_off[1] < 0.0  # without it the particle goes on into the wall
    # with it: exactly at the clearance (the nearest wall particle's plane is the floor), at rest normal to it
    np.testing.assert_allclose(x_on[1], 0.25 * dx, rtol=1e-9)
    assert v_on[1] == 0.0
    np.testing.assert_allclose(x_on[0], x_off[0])  # the tangential motion is left alone
    assert contacts.tolist() == [1]


def test_clearance_takes_a_particle_out_of_the_wall_layer(ti64):
    dx = 0.01
    x, v, contacts, _ = drop(0.25, -0.3 * dx, 0.0, steps=20)  # inside the first wall row
    assert x[1] >= 0.25 * dx - 1e-12
    assert contacts[0] >= 1


def test_clearance_leaves_a_tank_at_rest_untouched(ti64_exact):
    """Particles on the lattice sit 0.5 dx from the walls: with the clearance on, a tank at rest
    runs bit-identically to the one without it, and no contact is counted. Fast math off: with
    it on, the two compiled step kernels may round a sum differently in its last bit."""
    def run(clearance):
        scene = clearance_tank(clearance, water=((0.0, 0.0), (0.10, 0.06)))
        sim = Simulation(scene)
        for _ in range(30):
            dt, _ = sim.solver.next_dt()
            sim.solver.step(dt)
        return sim.snapshot(), sim.counters()["contacts"]

    on, contacts = run(0.25)
    off, _ = run(0.0)
    assert contacts.tolist() == [0]
    for name in ("x", "v", "rho", "p"):
        np.testing.assert_array_equal(on[name], off[name])


def test_wall_force_pressure_scaling_gives_each_phase_the_same_force_per_volume(ti64):
    """A water and an air particle at the same place relative to the floor's wall particles: the wall force's
    acceleration (with the force on less off) is the same for both with acceleration scaling, and 1000 times the
    water's for the air with pressure scaling, the same force per unit volume; the water's the same in both."""
    dx = 0.01
    phases = [{"name": "water", "rho0": 1000.0, "mu": 1e-3}, {"name": "air", "rho0": 1.0, "mu": 1.8e-5}]

    def two_phase_tank(reach, scaling):
        return scene_from_dict({
            "dim": 2, "domain": {"min": [0, 0], "max": [0.16, 0.16]}, "gravity": [0.0, -9.81], "phases": phases,
            "solids": [{"type": "tank", "min": [0, 0], "size": [0.16, 0.16]}],
            "fluids": [{"phase": "water", "min": [0, 0], "size": [0.08, 0.04]},
                       {"phase": "air", "min": [0.08, 0], "size": [0.08, 0.04]}],
            "numerics": {"dx": dx, "t_end": 1.0, "u_ref": 1.0, "precision": "f64", "wall_repulsion": reach,
                         "wall_repulsion_scaling": scaling},
        })

    def move(p):  # the first particle of each phase to 0.3 dx above the floor, at the same offset from its walls
        for phase, x in ((0, 0.055), (1, 0.115)):
            i = np.flatnonzero((p.kind == FLUID) & (p.phase == phase))[0]
            p.x[i] = [x, 0.3 * dx]

    def wall_force(reach, scaling):  # per phase: the moved particle's acceleration
        snap, a, params = accelerations(two_phase_tank(reach, scaling), move)
        out = []
        for phase in (0, 1):
            mine = np.flatnonzero((snap["kind"] == FLUID) & (snap["phase"] == phase))
            i = mine[np.argmin(snap["id"][mine])]
            assert snap["x"][i][1] == pytest.approx(0.3 * dx)
            out.append(a[i])
        return np.array(out), params

    off, _ = wall_force(0.0, "acceleration")
    pushes = {}
    for scaling, air_over_water in (("acceleration", 1.0), ("pressure", 1000.0)):
        on, _ = wall_force(0.9, scaling)
        pushes[scaling] = push = on - off
        assert push[0][1] > 0  # away from the floor
        np.testing.assert_allclose(push[1], air_over_water * push[0], rtol=1e-9)
    # the water's own push is the same either way: D = (0.1 c0)^2 for the densest phase (its size is
    # test_wall_force_is_monaghans_and_reaches_only_r0's)
    np.testing.assert_allclose(pushes["pressure"][0], pushes["acceleration"][0], rtol=1e-12)


def test_clearance_survives_the_stage_switch(ti32):
    """The stepped channel switches from inflow/outflow to periodic: the new stage's solver gets
    the surface frame of its own walls."""
    from sph_taichi.config import load_scene
    from sph_taichi.scene.build import solids_of, surface_frame

    from conftest import CONFIGS

    scene = load_scene(CONFIGS / "stepped_channel_d080.yaml", [
        "numerics.dx=0.0125", "numerics.t_end=0.06", "boundaries.stages.1.t=0.03", "probes=[]", "air.band_h=2",
        "numerics.wall_clearance=0.25"])
    sim = Simulation(scene)
    summary = sim.run(progress=False)
    assert summary["status"] == "ok"
    assert [e["stage"] for e in summary["stages"]] == ["periodic"]
    st = sim.solver.state
    n = st.n_active
    wall = st.kind.to_numpy()[:n] == WALL
    x = st.x.to_numpy()[:n][wall].astype(np.float64)
    sd = st.wall_sd.to_numpy()[:n][wall]
    normal = st.wall_n.to_numpy()[:n][wall]
    sd_ref, n_ref = surface_frame(solids_of(scene, sim.params), x, sim.params.dx)
    np.testing.assert_allclose(sd, sd_ref, atol=1e-4 * sim.params.dx)
    np.testing.assert_allclose(normal, n_ref, atol=1e-4)
    assert np.all(sd < 0)


def leave_the_floor(separation: str, pair_walk: str, v0: float = 1.0, size: int = 1):
    """A size x size block of water particles, the lowest row 0.5 dx above the floor, moving straight up at
    v0 without gravity: the densities of its particles (in id order) at every step until all are beyond the
    floor's support, and the velocity of the first one then."""
    scene = scene_from_dict({
        "dim": 2, "domain": {"min": [0, 0], "max": [0.16, 0.16]}, "gravity": [0.0, 0.0],
        "phases": [{"name": "water", "rho0": 1000.0, "mu": 1e-3}],
        "solids": [{"type": "tank", "min": [0, 0], "size": [0.16, 0.16]}],
        "fluids": [{"phase": "water", "min": [0.07, 0.0], "size": [0.01 * size, 0.01 * size]}],
        "numerics": {"dx": 0.01, "t_end": 1.0, "u_ref": 1.0, "precision": "f64", "artificial_viscosity": 0.0,
                     "wall_separation": separation},
        "runtime": {"pair_walk": pair_walk},
    })
    params = derive(scene)
    particles = build_particles(scene, params)
    i = np.flatnonzero(particles.kind == FLUID)
    assert i.size == size * size
    particles.v[i] = [0.0, v0]
    sim = Simulation(scene, params, particles)
    rho = []
    while True:
        dt, _ = sim.solver.next_dt()
        sim.solver.step(dt)
        snap = sim.snapshot()
        k = np.flatnonzero(snap["kind"] == FLUID)
        k = k[np.argsort(snap["id"][k])]
        rho.append(snap["rho"][k].astype(np.float64))
        if snap["x"][k, 1].min() > 0.5 * params.dx + params.support + params.dx:  # clear of the floor's support
            return np.array(rho) / 1000.0, snap["v"][k[0]]


@pytest.mark.parametrize("pair_walk", ["gather", "once"])
def test_a_particle_leaving_a_wall_in_tension_keeps_its_density_with_wall_separation_free(ti64, pair_walk):
    stretch, v_stretch = leave_the_floor("stretch", pair_walk)
    free, v_free = leave_the_floor("free", pair_walk)
    stretch, free = stretch[:, 0], free[:, 0]
    # Eq. 6 as it stands: the floor's share of the support goes with it (0.789 rho0 here; nothing pulls it
    # back, since wall pairs never pull in the momentum sum)
    assert stretch[-1] < 0.85
    # free: the floor stretches it only while its pressure is not below zero, i.e. in its first step
    # (taken at rho0), and after it the density stays where that step left it
    assert stretch[0] == pytest.approx(free[0], rel=1e-12) and free[0] > 0.98
    assert free.min() > free[0] - 1e-4
    assert v_free[1] > 0.5  # it did leave


@pytest.mark.parametrize("pair_walk", ["gather", "once"])
def test_wall_separation_isolated_frees_a_lone_particle_and_leaves_a_block_to_eq6(ti64, pair_walk):
    # a lone particle (fluid share 0.32 at h/dx 1.2, below numerics.isolated_share 0.5) is freed as with free
    lone, _ = leave_the_floor("isolated", pair_walk)
    lone_free, _ = leave_the_floor("free", pair_walk)
    np.testing.assert_allclose(lone, lone_free, rtol=1e-12)
    # a 3 x 3 block (shares 0.6 to 0.95) is not: Eq. 6 as with stretch, while free keeps its density
    block, _ = leave_the_floor("isolated", pair_walk, size=3)
    block_stretch, _ = leave_the_floor("stretch", pair_walk, size=3)
    block_free, _ = leave_the_floor("free", pair_walk, size=3)
    np.testing.assert_allclose(block, block_stretch, rtol=1e-12)
    assert block_stretch.min() < 0.9 < block_free.min()  # 0.856 and 0.989 (its lowest row as it parts)


# ---------------------------------------------------------------- wall tension

def tension_block(wall_tension: bool, pair_walk: str):
    """A block of water at rest on the floor of a tank without gravity, all of it at 0.999 rho0 (p of about
    -100 Pa), with the wall clearance that wall_tension needs: the accelerations of its particles (in id order)
    and their positions, from the first walk."""
    scene = scene_from_dict({
        "dim": 2, "domain": {"min": [0, 0], "max": [0.16, 0.16]}, "gravity": [0.0, 0.0],
        "phases": [{"name": "water", "rho0": 1000.0, "mu": 1e-3}],
        "solids": [{"type": "tank", "min": [0, 0], "size": [0.16, 0.16]}],
        "fluids": [{"phase": "water", "min": [0.0, 0.0], "size": [0.16, 0.08]}],
        "numerics": {"dx": 0.01, "t_end": 1.0, "u_ref": 1.0, "precision": "f64", "artificial_viscosity": 0.0,
                     "wall_tension": wall_tension, "wall_clearance": 0.25},
        "runtime": {"pair_walk": pair_walk},
    })
    params = derive(scene)
    particles = build_particles(scene, params)
    particles.rho[particles.kind == FLUID] = 999.0
    sim = Simulation(scene, params, particles)
    snap = sim.snapshot()
    k = np.flatnonzero(snap["kind"] == FLUID)
    k = k[np.argsort(snap["id"][k])]
    assert np.all(snap["p"][k] < -50.0)
    return sim.solver.state.a.to_numpy()[k], snap["x"][k], params


@pytest.mark.parametrize("pair_walk", ["gather", "once"])
def test_wall_tension_lets_a_wall_hold_fluid_in_tension(ti64, pair_walk):
    a_floor, x, params = tension_block(False, pair_walk)
    a_pull, x2, _ = tension_block(True, pair_walk)
    np.testing.assert_array_equal(x, x2)
    dx = params.dx
    bottom = x[:, 1] < dx  # the row next to the floor, away from the side walls and the free surface
    inner = (x[:, 0] > 3 * dx) & (x[:, 0] < 0.16 - 3 * dx)
    row = bottom & inner
    assert row.sum() >= 8
    # floored: the floor's pairs add nothing, and the fluid above, in tension, pulls the row off the floor
    assert np.all(a_floor[row, 1] > 1.0)
    # with the tension: the floor's pairs pull as the fluid's do, and a uniform tension exerts no net force
    assert np.all(np.abs(a_pull[row, 1]) < 0.01 * a_floor[row, 1].min())  # 9.0 and 0.009 m/s^2
    # away from the walls nothing changes
    far = (x[:, 1] > 3 * dx) & (x[:, 1] < 0.08 - 3 * dx) & inner
    assert far.sum() >= 8
    np.testing.assert_array_equal(a_pull[far], a_floor[far])


def test_wall_tension_without_the_wall_clearance_is_refused():
    from sph_taichi.config import ConfigError

    scene = tank(0.0)
    scene.numerics.wall_tension = True
    with pytest.raises(ConfigError, match=r"numerics.wall_tension: true needs numerics.wall_clearance above 0"):
        derive(scene)
    scene.numerics.wall_clearance = 0.25
    assert derive(scene).wall_tension
    # verlet refuses the clearance, so it names the tension itself rather than ask for the clearance
    scene.numerics.wall_clearance = 0.0
    scene.numerics.integrator = "verlet"
    with pytest.raises(ConfigError, match=r"verlet' cannot run this scene: numerics.wall_tension is not supported"):
        derive(scene)

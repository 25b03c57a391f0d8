"""The short-range wall force (numerics.wall_repulsion): its size, its reach, and that it stops a
particle the wall pressure lets through."""
import numpy as np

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

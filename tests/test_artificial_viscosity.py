"""The artificial viscosity with the walls (numerics.artificial_viscosity_walls): on, a fluid particle
sliding along a no-slip wall is slowed by the wall particles it approaches; off, the walls add no
artificial viscosity, and the fluid pairs keep theirs."""
import numpy as np
import pytest

from sph_taichi.config import scene_from_dict
from sph_taichi.params import derive
from sph_taichi.scene.build import build_particles
from sph_taichi.simulation import Simulation
from sph_taichi.state import FLUID, WALL


def sliding_block(alpha: float, walls: bool, walk: str):
    return scene_from_dict({
        "dim": 2, "domain": {"min": [0, 0], "max": [0.16, 0.16]}, "gravity": [0.0, 0.0],
        "phases": [{"name": "water", "rho0": 1000.0, "mu": 1e-3}],
        "solids": [{"type": "tank", "min": [0, 0], "size": [0.16, 0.16]}],
        "fluids": [{"phase": "water", "min": [0.04, 0.0], "size": [0.08, 0.06]}],
        "numerics": {"dx": 0.01, "t_end": 1.0, "u_ref": 1.0, "precision": "f64", "artificial_viscosity": alpha,
                     "artificial_viscosity_walls": walls},
        "runtime": {"pair_walk": walk},
    })


def first_accelerations(scene, velocity):
    """The accelerations of the initial state with every water particle moving at ``velocity`` (a
    vector, or a function of the positions)."""
    params = derive(scene)
    particles = build_particles(scene, params)
    fluid = particles.kind == FLUID
    particles.v[fluid] = velocity(particles.x[fluid]) if callable(velocity) else velocity
    sim = Simulation(scene, params, particles)
    snap = sim.snapshot()
    n = len(snap["x"])
    order = np.argsort(snap["id"])
    return (snap["x"][order], snap["kind"][order], sim.solver.state.a.to_numpy()[:n][order], params)


@pytest.mark.parametrize("walk", ["gather", "once"])
def test_walls_take_part_in_the_artificial_viscosity_only_when_asked(ti64_exact, walk):
    u = (0.5, 0.0)  # the block slides along the floor; its own pairs have v_ab = 0
    x, kind, a_on, params = first_accelerations(sliding_block(0.05, True, walk), u)
    _, _, a_off, _ = first_accelerations(sliding_block(0.05, False, walk), u)
    _, _, a_none, _ = first_accelerations(sliding_block(0.0, True, walk), u)
    fluid = kind == FLUID
    # off: the fluid pairs' artificial viscosity is there but zero (v_ab = 0), and the walls add none,
    # so the accelerations are those of no artificial viscosity at all, to the bit
    np.testing.assert_array_equal(a_off[fluid], a_none[fluid])
    # on: the wall particles ahead of a sliding particle approach it and slow it down, within the
    # support of the wall layers only
    wall_x = x[kind == WALL]
    near = np.array([np.min(np.linalg.norm(wall_x - p, axis=1)) < params.support for p in x[fluid]])
    assert near.any() and (~near).any()
    drag = (a_on - a_off)[fluid]
    np.testing.assert_array_equal(drag[~near], 0.0)
    floor = near & (x[fluid][:, 1] < params.support)
    assert np.all(drag[floor, 0] < 0.0)
    # about alpha c0 h u / h^2 in size: the scale of the wall friction it makes
    scale = 0.05 * params.c0 * params.h * u[0] / params.h ** 2
    assert 0.01 * scale < np.abs(drag[floor, 0]).max() < 10 * scale


@pytest.mark.parametrize("walk", ["gather", "once"])
def test_fluid_pairs_keep_their_artificial_viscosity_without_the_walls(ti64_exact, walk):
    def squeeze(x):  # the block compressed along x: its own pairs approach each other
        return np.stack([-2.0 * (x[:, 0] - 0.08), np.zeros(len(x))], axis=1)

    x, kind, a_on, params = first_accelerations(sliding_block(0.05, True, walk), squeeze)
    _, _, a_off, _ = first_accelerations(sliding_block(0.05, False, walk), squeeze)
    _, _, a_none, _ = first_accelerations(sliding_block(0.0, True, walk), squeeze)
    fluid = kind == FLUID
    wall_x = x[kind == WALL]
    far = np.array([np.min(np.linalg.norm(wall_x - p, axis=1)) >= params.support for p in x[fluid]])
    assert far.any()
    # away from the walls the switch changes nothing, and the artificial viscosity is at work there
    np.testing.assert_array_equal(a_off[fluid][far], a_on[fluid][far])
    scale = 0.05 * params.c0 * params.h * 2.0 * params.dx / params.h ** 2
    assert np.abs(a_off[fluid][far] - a_none[fluid][far]).max() > 0.01 * scale


def test_the_key_reaches_the_parameters_and_defaults_to_on():
    assert derive(sliding_block(0.05, False, "gather")).artificial_viscosity_walls is False
    from sph_taichi.config.schema import Numerics

    assert Numerics.model_fields["artificial_viscosity_walls"].default is True

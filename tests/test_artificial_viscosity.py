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
    return (snap["x"][order], snap["kind"][order], sim.solver.state.a.to_numpy()[:n][order], params,
            {k: snap[k][order] for k in ("rho", "v")})


def grad_w_cubic(r, h):
    """grad_a W_ab of the paper's cubic spline in 2D (physics.md section 2: W = 15/(7 pi h^2) f(q),
    f = [(2-q)^3 - 4(1-q)^3]/6 for q <= 1, (2-q)^3/6 for 1 <= q <= 2), for rows r = x_a - x_b."""
    d = np.linalg.norm(r, axis=1)
    q = d / h
    dfdq = np.where(q <= 1.0, 2.0 * (1.0 - q) ** 2 - 0.5 * (2.0 - q) ** 2, -0.5 * (2.0 - q) ** 2)
    dfdq = np.where(q < 2.0, dfdq, 0.0)
    return (15.0 / (7.0 * np.pi * h**2) * dfdq / (h * d))[:, None] * r


def wall_artificial_viscosity(x, v, rho, kind, params, alpha):
    """Brute force over the wall neighbours of each fluid particle a, from the documented term
    (terms.artificial_viscosity_monaghan and the solver's wall neighbour): the wall b enters with
    m_b = rho_b dx^2 (rho_b its extrapolated density), its own velocity v_b (zero at rest), and
    -m_b Pi_ab grad_a W_ab, Pi_ab = -alpha c0 h min(v_ab . r_ab, 0) / (rho_ab (r^2 + 0.01 h^2)),
    rho_ab = (rho_a + rho_b)/2."""
    h, dx = params.h, params.dx
    walls = np.flatnonzero(kind == WALL)
    out = np.zeros((int(np.sum(kind == FLUID)), 2))
    for n, a in enumerate(np.flatnonzero(kind == FLUID)):
        r = x[a] - x[walls]
        r2 = np.sum(r * r, axis=1)
        near = (r2 < (2.0 * h) ** 2) & (r2 > 0.0)
        b = walls[near]
        r, r2 = r[near], r2[near]
        vr = np.sum((v[a] - v[b]) * r, axis=1)
        m_b = rho[b] * dx**2
        pi_ab = -alpha * params.c0 * h * np.minimum(vr, 0.0) / (0.5 * (rho[a] + rho[b]) * (r2 + 0.01 * h * h))
        out[n] = np.sum((-m_b * pi_ab)[:, None] * grad_w_cubic(r, h), axis=0)
    return out


@pytest.mark.parametrize("walk", ["gather", "once"])
def test_walls_take_part_in_the_artificial_viscosity_only_when_asked(ti64_exact, walk):
    u = (0.5, 0.0)  # the block slides along the floor; its own pairs have v_ab = 0
    x, kind, a_on, params, st = first_accelerations(sliding_block(0.05, True, walk), u)
    _, _, a_off, _, _ = first_accelerations(sliding_block(0.05, False, walk), u)
    _, _, a_none, _, _ = first_accelerations(sliding_block(0.0, True, walk), u)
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
    # the size: the documented term summed over each particle's wall neighbours in numpy (the fluid pairs
    # add nothing, v_ab = 0); the walls at rest, at the density of the fluid at rest (p = 0, no gravity)
    assert params.kernel == "cubic_spline"
    wall = kind == WALL
    np.testing.assert_array_equal(st["v"][wall], 0.0)
    np.testing.assert_allclose(st["rho"], 1000.0, rtol=1e-12)
    want = wall_artificial_viscosity(x, st["v"], st["rho"], kind, params, 0.05)
    assert np.abs(want[floor, 0]).min() > 0.0
    np.testing.assert_allclose(drag, want, rtol=1e-9, atol=1e-12 * np.abs(want).max())


@pytest.mark.parametrize("walk", ["gather", "once"])
def test_fluid_pairs_keep_their_artificial_viscosity_without_the_walls(ti64_exact, walk):
    def squeeze(x):  # the block compressed along x: its own pairs approach each other
        return np.stack([-2.0 * (x[:, 0] - 0.08), np.zeros(len(x))], axis=1)

    x, kind, a_on, params, _ = first_accelerations(sliding_block(0.05, True, walk), squeeze)
    _, _, a_off, _, _ = first_accelerations(sliding_block(0.05, False, walk), squeeze)
    _, _, a_none, _, _ = first_accelerations(sliding_block(0.0, True, walk), squeeze)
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


@pytest.mark.parametrize("av", [False, True])
def test_the_pair_once_walks_shared_scalar_gives_both_ends_viscous_terms(ti64, av):
    """terms.viscous_pair_scalar: m_b C grad_a W_ab and -m_a C grad_a W_ab are, for a and for b, what the
    Kajtar-Monaghan viscosity and the artificial viscosity give from each end of the pair (random pairs of
    two phases, approaching and separating, mu = 0 at one end for some)."""
    import taichi as ti

    from sph_taichi.physics import terms

    rng = np.random.default_rng(11)
    n = 200
    cols = {k: ti.field(ti.f64, n) for k in ("m_a", "m_b", "rho_a", "rho_b", "mu_a", "mu_b")}
    vals = {"m_a": rng.uniform(0.01, 1, n), "m_b": rng.uniform(0.01, 1, n), "rho_a": rng.uniform(1, 1000, n),
            "rho_b": rng.uniform(1, 1000, n), "mu_a": rng.uniform(0, 1e-3, n), "mu_b": rng.uniform(0, 2e-5, n)}
    vals["mu_a"][::7] = 0.0
    vals["mu_b"][::7] = 0.0  # no viscous coupling at all
    for k, f in cols.items():
        f.from_numpy(vals[k])
    r = ti.Vector.field(2, ti.f64, n)
    v = ti.Vector.field(2, ti.f64, n)
    r.from_numpy(rng.uniform(-0.02, 0.02, (n, 2)))
    v.from_numpy(rng.normal(size=(n, 2)))
    got = ti.Vector.field(4, ti.f64, n)
    want = ti.Vector.field(4, ti.f64, n)
    h, eta2h2, c_mu, alpha_c0_h = 0.013, 0.01 * 0.013**2, 8.0, 0.02 * 30.0 * 0.013

    @ti.kernel
    def run():
        for k in range(n):
            m_a, m_b, rho_a, rho_b = cols["m_a"][k], cols["m_b"][k], cols["rho_a"][k], cols["rho_b"][k]
            mu_a, mu_b = cols["mu_a"][k], cols["mu_b"][k]
            rr, vv = r[k], v[k]
            r2 = rr.dot(rr)
            gradW = rr * (1.0 + r2)  # any vector along r
            c = terms.viscous_pair_scalar(rho_a, rho_b, mu_a, mu_b, vv.dot(rr), r2, h, eta2h2, c_mu, alpha_c0_h, av)
            fa = (m_b * c) * gradW
            fb = -(m_a * c) * gradW
            got[k] = ti.Vector([fa[0], fa[1], fb[0], fb[1]])
            ga = terms.viscous_kajtar_monaghan(m_b, rho_a, rho_b, mu_a, mu_b, vv, rr, r2, h, eta2h2, c_mu, gradW)
            gb = terms.viscous_kajtar_monaghan(m_a, rho_b, rho_a, mu_b, mu_a, -vv, -rr, r2, h, eta2h2, c_mu, -gradW)
            if ti.static(av):
                ga += terms.artificial_viscosity_monaghan(m_b, rho_a, rho_b, vv, rr, r2, alpha_c0_h, eta2h2, gradW)
                gb += terms.artificial_viscosity_monaghan(m_a, rho_b, rho_a, -vv, -rr, r2, alpha_c0_h, eta2h2,
                                                          -gradW)
            want[k] = ti.Vector([ga[0], ga[1], gb[0], gb[1]])

    run()
    g, w = got.to_numpy(), want.to_numpy()
    assert np.abs(w).max() > 0 and np.any(w[:, 0] == 0.0)
    np.testing.assert_allclose(g, w, rtol=1e-12, atol=1e-14 * np.abs(w).max())

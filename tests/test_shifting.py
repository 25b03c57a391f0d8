"""Particle shifting (numerics.shifting): the displacement is the formula of the schema, it fades
out at a free surface, and it keeps the Taylor-Green vortex from clustering along its strain."""
import numpy as np
import pytest

from sph_taichi.config import scene_from_dict
from sph_taichi.params import derive
from sph_taichi.physics.kernels import get_kernel
from sph_taichi.scene.build import build_particles
from sph_taichi.scene.taylor_green import taylor_green_energy_ratio, taylor_green_scene, taylor_green_start
from sph_taichi.simulation import Simulation
from sph_taichi.state import FLUID

DX = 0.01
U = 0.3  # the uniform stream: every particle's speed, so the U of D = A h U dt is exact


def strip(shifting: float | None):
    """Water periodic along x, free surfaces above and below, no gravity and no walls."""
    extra = {} if shifting is None else {"shifting": shifting}
    return scene_from_dict({
        "dim": 2, "domain": {"min": [0, 0], "max": [0.12, 0.1], "periodic": [{"axis": "x"}]},
        "gravity": [0.0, 0.0],
        "phases": [{"name": "water", "rho0": 1000.0, "mu": 1e-3}],
        "fluids": [{"phase": "water", "min": [0, 0.02], "size": [0.12, 0.06], "pressure": "zero"}],
        "numerics": {"dx": DX, "t_end": 1.0, "u_ref": 1.0, "precision": "f64", "artificial_viscosity": 0.0,
                     **extra},
        # one walk for every run (either walk adds the same sums, in another order): the off/on
        # comparisons below are to the bit
        "runtime": {"pair_walk": "gather"},
    })


def one_step(shifting: float | None, dt: float):
    scene = strip(shifting)
    params = derive(scene)
    p = build_particles(scene, params)
    rng = np.random.default_rng(7)
    p.x[:, 1] += rng.uniform(-0.2, 0.2, len(p.x)) * DX  # off the lattice, so grad C is not zero
    p.x[:, 0] += rng.uniform(-0.2, 0.2, len(p.x)) * DX
    p.v[:] = 0.0
    p.v[:, 0] = U
    sim = Simulation(scene, params, p)
    assert sim.solver.last_stats["vmax"] == pytest.approx(U)
    sim.solver.step(dt)
    snap = sim.snapshot()
    order = np.argsort(snap["id"])
    return {k: v[order] for k, v in snap.items()}, params


def expected_shift(snap, params, A: float, dt: float):
    """-A h U dt fade sum_b V_b (1 + 0.2 (W/W(dx))^4) grad_a W_ab at the positions of the step's end."""
    kern = get_kernel(params.kernel)
    h = params.h
    x = snap["x"].astype(np.float64)
    L = params.domain_hi[0] - params.domain_lo[0]
    V = params.phases[0].mass / snap["rho"].astype(np.float64)
    out = np.zeros_like(x)
    div = np.zeros(len(x))
    for a in range(len(x)):
        r = x[a] - x
        r[:, 0] -= L * np.round(r[:, 0] / L)  # the periodic image
        d = np.linalg.norm(r, axis=1)
        near = (d < 2 * h) & (d > 0)
        q = d[near] / h
        grad = r[near] * (params.kernel_alpha / h * kern.df_np(q) / d[near])[:, None]
        wq = kern.f_np(q) / kern.f_np(DX / h)
        out[a] = (V[near] * (1 + 0.2 * wq**4))[:, None].T @ grad
        div[a] = -np.sum(V[near] * np.einsum("ij,ij->i", r[near], grad))
    fade = np.clip(2.0 * (div - 1.5), 0.0, 1.0)
    return -A * h * U * dt * fade[:, None] * out, div


def test_shift_is_the_formula_and_fades_out_at_the_free_surface(ti64):
    dt = 2e-4
    A = 6.0
    plain, params = one_step(0.0, dt)
    shifted, _ = one_step(A, dt)
    assert np.array_equal(plain["id"], shifted["id"])
    # everything but the position is the same: the shift comes after the step's sums
    np.testing.assert_array_equal(plain["v"], shifted["v"])
    np.testing.assert_array_equal(plain["rho"], shifted["rho"])
    moved = shifted["x"].astype(np.float64) - plain["x"]
    expected, div = expected_shift(plain, params, A, dt)
    scale = np.abs(expected).max()
    assert scale > 1e-3 * U * dt  # a shift worth testing: a visible fraction of the step's advection
    np.testing.assert_allclose(moved, expected, atol=1e-9 * scale + 1e-15)
    surface = div < 1.5
    interior = div >= 2.0
    assert surface.sum() >= 12 and interior.sum() >= 12  # rows of both kinds
    assert np.all(moved[surface] == 0.0)
    assert np.all(np.linalg.norm(moved[interior], axis=1) > 0.0)


def test_shifting_off_leaves_the_step_unchanged(ti64_exact):
    """shifting = 0 compiles the term out; the state matches a scene without the key, bit for bit."""
    a, _ = one_step(0.0, 2e-4)
    assert derive(strip(None)).shifting == 0.0
    b, _ = one_step(None, 2e-4)
    for k in ("x", "v", "rho"):
        np.testing.assert_array_equal(a[k], b[k])


def taylor_green_energy(shifting: float, n: int = 25, t_end: float = 0.5):
    """E/E0 over exp(2 b t) at t_end for the Re = 100 vortex in the unit box (U = 1, c0 = 10)."""
    scene = taylor_green_scene(1.0 / n, t_end, numerics={"precision": "f64", "shifting": shifting},
                               output={"interval": t_end})
    params, p = taylor_green_start(scene)
    energy = []

    def observe(sim, snap):
        v = snap["v"][snap["kind"] == FLUID].astype(np.float64)
        energy.append((sim.t, float(np.sum(v * v))))

    sim = Simulation(scene, params, p)
    summary = sim.run(progress=False, observers=(observe,))
    assert summary["status"] == "ok"
    (t0, e0), (t1, e1) = energy[0], energy[-1]
    assert t0 == 0.0 and t1 == pytest.approx(t_end)
    return e1 / e0 / float(taylor_green_energy_ratio(t1))


def test_shifting_keeps_the_taylor_green_decay(ti64):
    """Unshifted, the lattice clusters along the strain by t = 0.2 and the vortex loses most of its
    energy (E/E0 over the exact decay measured at 0.2 to 0.4 at 20 to 50 particles per side); with
    A = 6 it stays within about 5 % (0.95 measured at 25 per side, the resolution here; 0.89 at 20)."""
    plain = taylor_green_energy(0.0)
    shifted = taylor_green_energy(6.0)
    print(f"E/E0 over exact at t = 0.5: unshifted {plain:.3f}, A = 6 {shifted:.3f}")
    assert plain < 0.5  # most of it lost (0.227 measured)
    assert abs(shifted - 1.0) < 0.07  # within about 5 % (0.949 measured)

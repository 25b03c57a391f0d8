"""The time integrators (numerics.integrator): midpoint, with its two walks, and verlet, with one."""
import numpy as np
import pytest

from sph_taichi.analysis import surge_front
from sph_taichi.config import load_scene, scene_from_dict
from sph_taichi.simulation import Simulation

from conftest import CONFIGS

G = -9.81


def lone_particle(integrator: str, **numerics):
    """One water particle in an empty box: no neighbours, so its only acceleration is gravity."""
    return scene_from_dict({
        "dim": 2,
        "domain": {"min": [0, 0], "max": [1, 1]},
        "gravity": [0, G],
        "phases": [{"name": "water", "rho0": 1000.0, "mu": 1.0e-3}],
        "fluids": [{"phase": "water", "min": [0.5, 0.5], "size": [0.01, 0.01], "velocity": [0.3, 0.2]}],
        "numerics": {"dx": 0.01, "t_end": 1.0, "u_ref": 1.0, "precision": "f64", "integrator": integrator,
                     **numerics},
    }, check_geometry=False)  # it falls with nothing below it


@pytest.mark.parametrize("integrator", ["midpoint", "verlet"])
def test_free_fall_is_exact_with_steps_of_changing_length(ti64, integrator):
    """Under a constant acceleration both schemes are exact, also when the step length changes from step to
    step: verlet's v^{n+1} = v^{n-1} + (dt + dt_prev) a^n is, and 2 dt a^n (DualSPHysics' form) would be off by
    (dt - dt_prev) g per step. The Euler steps (every 3rd here) are exact too."""
    sim = Simulation(lone_particle(integrator, verlet_steps=3, verlet_filter=0.0))
    x0 = sim.snapshot()["x"][0].astype(np.float64)
    rho0 = sim.snapshot()["rho"][0]  # the build's hydrostatic density
    v0 = np.array([0.3, 0.2])
    g = np.array([0.0, G])
    t = 0.0
    steps = [1e-3, 2e-3, 0.5e-3, 1.5e-3, 1e-3, 3e-3, 0.7e-3, 2.2e-3] * 3
    for dt in steps:
        sim.solver.step(dt)
        t += dt
    snap = sim.snapshot()
    np.testing.assert_allclose(snap["v"][0], v0 + g * t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(snap["x"][0], x0 + v0 * t + 0.5 * g * t * t, rtol=0, atol=1e-12)
    assert snap["rho"][0] == rho0  # no pairs, no change


def test_the_filter_leaves_a_flow_at_constant_velocity_alone(ti64):
    """The Robert-Asselin filter adds nu (y^{n+1} - 2 y^n + y^{n-1}), zero for a velocity that changes
    linearly in equal steps: free fall with the filter on stays exact at a fixed step."""
    sim = Simulation(lone_particle("verlet", verlet_filter=0.1))
    v0 = np.array([0.3, 0.2])
    for _ in range(20):
        sim.solver.step(1e-3)
    np.testing.assert_allclose(sim.snapshot()["v"][0], v0 + np.array([0.0, G]) * 0.02, rtol=0, atol=1e-12)


def test_verlet_walks_once_and_takes_no_skin_limit(ti32):
    """One walk per step: the solver says so, its step limits have no skin entry, and the summary names the
    integrator."""
    scene = load_scene(CONFIGS / "dam_break.yaml", ["numerics.dx=0.0146", "numerics.t_end=0.02",
                                                     "numerics.integrator=verlet"])
    sim = Simulation(scene)
    assert sim.solver.verlet and sim.solver.pair_once
    summary = sim.run(progress=False)
    assert summary["status"] == "ok" and summary["integrator"] == "verlet"
    assert "skin" not in sim.solver.next_dt()[1] and summary["dt_limit_counts"].get("skin", 0) == 0


def test_verlet_and_midpoint_give_the_same_dam_break_front(ti32):
    """Both integrators approximate the same equations with errors of second order in dt: at t = 0.15 s the
    surge fronts of a coarse dam break (10 particles across the column) agree within half a spacing, and the
    water's kinetic energies within 2 %."""
    out = {}
    for integrator in ("midpoint", "verlet"):
        scene = load_scene(CONFIGS / "dam_break.yaml", ["numerics.dx=0.0146", "numerics.t_end=0.15",
                                                         f"numerics.integrator={integrator}"])
        sim = Simulation(scene)
        summary = sim.run(progress=False)
        assert summary["status"] == "ok"
        snap = sim.snapshot()
        fluid = snap["kind"] == 0
        out[integrator] = (surge_front(snap, 0.0146), 0.5 * (snap["v"][fluid].astype(float) ** 2).sum())
    (f_mid, e_mid), (f_ver, e_ver) = out["midpoint"], out["verlet"]
    assert f_mid > 0.2  # the front has moved well away from the column's foot at 0.146 m
    assert abs(f_ver - f_mid) < 0.5 * 0.0146, out
    assert abs(e_ver - e_mid) < 0.02 * e_mid, out

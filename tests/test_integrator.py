"""The time integrators (numerics.integrator): midpoint, with its two walks, and verlet, with one."""
import numpy as np
import pytest

from sph_taichi.analysis import surge_front
from sph_taichi.config import load_scene, scene_from_dict
from sph_taichi.simulation import Simulation

from conftest import CONFIGS

G = -9.81


def lone_particle(integrator: str, mu: float = 1.0e-3, **numerics):
    """One water particle in an empty box: no neighbours, so its only acceleration is gravity."""
    return scene_from_dict({
        "dim": 2,
        "domain": {"min": [0, 0], "max": [1, 1]},
        "gravity": [0, G],
        "phases": [{"name": "water", "rho0": 1000.0, "mu": mu}],
        "fluids": [{"phase": "water", "min": [0.5, 0.5], "size": [0.01, 0.01], "velocity": [0.3, 0.2]}],
        "numerics": {"dx": 0.01, "t_end": 1.0, "u_ref": 1.0, "precision": "f64", "integrator": integrator,
                     **numerics},
    }, check_geometry=False)  # it falls with nothing below it


@pytest.mark.parametrize("integrator, numerics", [
    ("midpoint", {}),
    ("verlet", {"verlet_filter": 0.0, "mu": 0.0}),  # refused in a viscous fluid (see the viscous step tests)
    ("verlet", {"verlet_filter": 0.05}),
    ("verlet", {"verlet_filter": 0.05, "verlet_steps": 3}),
    ("verlet", {"verlet_filter": 0.05, "verlet_damping": "lagged"}),
], ids=["midpoint", "verlet", "verlet-filter", "verlet-filter-euler3", "verlet-lagged"])
def test_free_fall_is_exact_with_steps_of_changing_length(ti64, integrator, numerics):
    """Under a constant acceleration both schemes are exact, also when the step length changes from step to
    step: verlet's v^{n+1} = v^{n-1} + (dt + dt_prev)
    a^n is, where 2 dt a^n (DualSPHysics' form) would be off by (dt - dt_prev) g per step, and so is the filter's
    second difference weighted for unequal steps, zero for a velocity linear in time. Euler steps are exact
    too."""
    sim = Simulation(lone_particle(integrator, **numerics))
    x0 = sim.snapshot()["x"][0].astype(np.float64)
    rho0 = sim.snapshot()["rho"][0]  # the build's hydrostatic density
    v0 = np.array([0.3, 0.2])
    g = np.array([0.0, G])
    t = 0.0
    steps = [1e-3, 1.5e-3, 1.2e-3, 0.3e-3, 1.4e-3, 1e-3, 2.9e-3, 1.1e-3] * 3
    for dt in steps:
        sim.solver.step(dt)
        t += dt
    snap = sim.snapshot()
    np.testing.assert_allclose(snap["v"][0], v0 + g * t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(snap["x"][0], x0 + v0 * t + 0.5 * g * t * t, rtol=0, atol=1e-12)
    assert snap["rho"][0] == rho0  # no pairs, no change


def test_verlet_takes_an_euler_step_where_there_is_no_step_before(ti64):
    """An Euler step where there is no step before (the start, and after initialise() again), and every
    numerics.verlet_steps where that is set; a step cut short (by an output time) stays a leapfrog step."""
    for every, dts, want in ((None, [1e-3, 1.5e-3, 0.2e-3, 1e-3, "init", 1.2e-3, 0.7e-3], [1, 0, 0, 0, 1, 0]),
                             (2, [1e-3] * 5, [1, 0, 1, 0, 1])):
        sim = Simulation(lone_particle("verlet", verlet_steps=every))
        solver = sim.solver
        kernel = solver._step_verlet
        flags = []

        def recording(dt, dt_prev, euler, kernel=kernel, flags=flags):
            flags.append(euler)
            return kernel(dt, dt_prev, euler)

        solver._step_verlet = recording
        for dt in dts:
            if dt == "init":
                solver.initialise()
            else:
                solver.step(dt)
        assert flags == want, (every, flags)


def jittered_rates(overrides: list[str]) -> dict[str, np.ndarray]:
    """The water's rates in a coarse dam break jittered off its lattice (positions, velocities, densities):
    the midpoint solver stepped by dt = 0 (its continuity sum at x, since the midpoints are x, then its
    momentum sum there), or verlet's one walk at the start; in id order, with the lagged damping's parts."""
    from sph_taichi.params import derive
    from sph_taichi.scene.build import build_particles

    scene = load_scene(CONFIGS / "dam_break.yaml", ["numerics.dx=0.0146", "numerics.precision=f64", *overrides])
    params = derive(scene)
    particles = build_particles(scene, params)
    rng = np.random.default_rng(3)
    fluid = particles.kind == 0
    particles.x[fluid] += rng.uniform(-0.3, 0.3, (fluid.sum(), 2)) * params.dx
    particles.v[fluid] = rng.uniform(-0.5, 0.5, (fluid.sum(), 2))
    particles.rho[fluid] *= 1.0 + rng.uniform(-0.01, 0.01, fluid.sum())
    sim = Simulation(scene, params, particles)
    if params.integrator == "midpoint":
        sim.solver._step(0.0, 0.0)
    st = sim.solver.state
    n = st.n_active
    order = np.argsort(st.id.to_numpy()[:n])
    keep = st.kind.to_numpy()[:n][order] == 0
    out = {}
    for name in ("drho", "a", "drho_d", "a_d"):
        if getattr(st, name) is not None:
            out[name] = getattr(st, name).to_numpy()[:n][order][keep]
    return out


@pytest.mark.parametrize("damping, extra", [("centred", []), ("lagged", ["numerics.density_diffusion=0.1"])],
                         ids=["centred", "lagged-delta"])
def test_verlet_sums_what_the_two_walks_sum_at_the_same_positions(ti64, damping, extra):
    """The one walk gives each particle the continuity and momentum rates of the two walks at the same
    positions, to round-off, in a dam break jittered off its lattice so that pairs with the walls come from
    both ends. With the damping of the walk before, the walk sums the viscosities and the density diffusion
    apart: the two parts add up to the two walks' rates, and the rest is what the two walks sum without any
    damping term (no artificial viscosity, no viscosity, no density diffusion)."""
    mid = jittered_rates(["numerics.integrator=midpoint", *extra])
    ver = jittered_rates(["numerics.integrator=verlet", f"numerics.verlet_damping={damping}", *extra])
    d_mid, a_mid = mid["drho"], mid["a"]
    assert np.abs(d_mid).max() > 1.0 and np.abs(a_mid).max() > 10.0  # the jitter made rates to compare
    d_ver, a_ver = ver["drho"], ver["a"]
    if damping == "lagged":
        free = jittered_rates(["numerics.integrator=midpoint", "numerics.artificial_viscosity=0", "phases.0.mu=0"])
        np.testing.assert_allclose(d_ver, free["drho"], rtol=0, atol=1e-9 * np.abs(free["drho"]).max())
        np.testing.assert_allclose(a_ver, free["a"], rtol=0, atol=1e-9 * np.abs(free["a"]).max())
        assert np.abs(ver["a_d"]).max() > 0.01 * np.abs(a_ver).max()
        assert np.abs(ver["drho_d"]).max() > 0.01 * np.abs(d_ver).max()
        d_ver, a_ver = d_ver + ver["drho_d"], a_ver + ver["a_d"]
    np.testing.assert_allclose(d_ver, d_mid, rtol=0, atol=1e-9 * np.abs(d_mid).max())
    np.testing.assert_allclose(a_ver, a_mid, rtol=0, atol=1e-9 * np.abs(a_mid).max())


def test_an_air_particle_the_refill_adds_takes_an_euler_first_step(ti64):
    """A particle put on a free node has no step before: the refill marks it, and its first step under verlet
    is an Euler step (its kept velocity and density are those it was given), not a leapfrog from nothing."""
    from test_two_phase import WATER_LAYER, small_tank

    scene = small_tank(1.0, 1.8e-5, {"dx": 0.01, "t_end": 1.0, "u_ref": 1.4, "momentum": "hu_adams",
                                     "mass_modification": "light", "integrator": "verlet", "precision": "f64",
                                     "guard": {"remove_escaped": ["air"]}},
                       fluids=(WATER_LAYER,), air={"phase": "air", "band_h": 1.0, "refill_every": 1})
    sim = Simulation(scene)
    st = sim.solver.state
    ids0 = set(sim.snapshot()["id"])
    sim.solver.step(sim.solver.next_dt()[0])  # the band's free nodes get air after this step
    n = st.n_active
    ids = st.id.to_numpy()[:n]
    new = np.array([i not in ids0 for i in ids])
    assert new.sum() > 0 and np.all(st.rho_prev.to_numpy()[:n][new] == -1.0)
    added_ids = set(ids[new])
    given = {i: (v, r) for i, v, r in zip(ids[new], st.v.to_numpy()[:n][new], st.rho.to_numpy()[:n][new])}
    sim.solver.step(sim.solver.next_dt()[0])
    n = st.n_active
    ids = st.id.to_numpy()[:n]
    v_prev, rho_prev = st.v_prev.to_numpy()[:n], st.rho_prev.to_numpy()[:n]
    for k in np.flatnonzero([i in added_ids for i in ids]):
        v, r = given[ids[k]]
        assert np.array_equal(v_prev[k], v) and rho_prev[k] == r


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


def test_verlet_lagged_damping_runs_the_density_diffusion_that_centred_refuses(ti32):
    """The density diffusion under the leapfrog: refused with the damping at n (it grows at any step), run with
    the damping of the walk before, where a coarse dam break keeps its water within 2 % of rho0 to t = 0.1 s."""
    from sph_taichi.config import ConfigError
    from sph_taichi.params import derive

    base = ["numerics.dx=0.0146", "numerics.t_end=0.1", "numerics.integrator=verlet", "numerics.density_diffusion=0.1"]
    with pytest.raises(ConfigError, match="verlet_damping"):
        derive(load_scene(CONFIGS / "dam_break.yaml", base))
    sim = Simulation(load_scene(CONFIGS / "dam_break.yaml", base + ["numerics.verlet_damping=lagged"]))
    assert sim.solver.lag and sim.solver.lag_dd
    summary = sim.run(progress=False)
    assert summary["status"] == "ok", summary["message"]
    assert summary["final"]["max_density_error"] < 0.02


def test_verlet_lagged_damping_advances_with_the_walk_befores_damping(ti64):
    """numerics.verlet_damping lagged: a leapfrog step advances v with this walk's pressure rate (here gravity
    alone) and the damping rate of the walk before (set by hand: a lone particle has none), and keeps this
    walk's damping for the next step; the Euler step after initialise() takes this walk's own."""
    sim = Simulation(lone_particle("verlet", verlet_filter=0.0, verlet_damping="lagged"))
    solver, st = sim.solver, sim.solver.state
    solver.step(1e-3)  # the Euler first step
    solver.step(1e-3)
    v_prev, v = st.v_prev.to_numpy()[0].copy(), st.v.to_numpy()[0].copy()
    d_old, d_now = np.array([0.7, -0.4]), np.array([-2.0, 3.0])
    st.a_d_old[0] = d_old
    st.a_d[0] = d_now
    solver.step(2e-3)  # dt_prev = 1e-3
    np.testing.assert_allclose(st.v.to_numpy()[0], v_prev + 3e-3 * (np.array([0.0, G]) + d_old), rtol=0, atol=1e-12)
    np.testing.assert_allclose(st.v_prev.to_numpy()[0], v, rtol=0, atol=1e-12)
    np.testing.assert_allclose(st.a_d_old.to_numpy()[0], d_now, rtol=0, atol=0)
    solver.initialise()  # no step before: the next is an Euler step, with the damping of its own walk (0 here)
    st.a_d[0] = d_now
    v = st.v.to_numpy()[0].copy()
    solver.step(1e-3)
    np.testing.assert_allclose(st.v.to_numpy()[0], v + 1e-3 * (np.array([0.0, G]) + d_now), rtol=0, atol=1e-12)


def _iterate_decay(s: float, integrator: str, damping: str = "centred", nu: float = 0.0, steps: int = 4000):
    """The schemes step by step on dv/dt = -sigma v (s = sigma dt), written out apart from
    physics/integrators.py's matrices: the largest |v| over the last 100 steps, from v = 1 and an Euler first
    step."""
    v, out = 1.0, []
    if integrator == "midpoint":
        a = -s * v
        for _ in range(steps):
            vh = v + 0.5 * a
            a = -s * vh
            v = vh + 0.5 * a
            out.append(abs(v))
        return max(out[-100:])
    v_prev, v = v, v - s * v  # the Euler first step
    d_old = s * v_prev
    for _ in range(steps):
        d = d_old if damping == "lagged" else s * v
        d_old = s * v
        v_new = v_prev - 2.0 * d
        v_prev = v + nu * (v_new - 2.0 * v + v_prev)
        v = v_new
        out.append(abs(v))
    return max(out[-100:])


@pytest.mark.parametrize("integrator, damping, nu, closed_form", [
    ("midpoint", "centred", 0.0, 2.0),
    ("verlet", "centred", 0.05, 2 * 0.05 / 1.05),
    ("verlet", "centred", 0.1, 2 * 0.1 / 1.1),
    ("verlet", "lagged", 0.0, 1.0),
    ("verlet", "lagged", 0.05, None),
])
def test_each_integrator_keeps_a_decaying_mode_up_to_its_limit(integrator, damping, nu, closed_form):
    """physics/integrators.py's s* (the largest sigma dt at which a scheme keeps dv/dt = -sigma v from growing):
    the closed forms where there are some (2 for midpoint, 2 nu / (1 + nu) for the filtered leapfrog, 1 for
    the lagged damping unfiltered), and the schemes iterated by hand decay 2 % below s* and grow 2 % above."""
    from sph_taichi.physics.integrators import decay_step_limit

    limit = decay_step_limit(integrator, damping, nu)
    if closed_form is not None:
        assert limit == pytest.approx(closed_form, abs=1e-5)
    assert _iterate_decay(0.98 * limit, integrator, damping, nu) < 1.0
    assert _iterate_decay(1.02 * limit, integrator, damping, nu) > 2.0  # 11 after 4000 steps for the slowest


def test_the_unfiltered_centred_leapfrog_lets_a_decaying_mode_grow_at_any_step():
    from sph_taichi.physics.integrators import decay_step_limit

    assert decay_step_limit("verlet", "centred", 0.0) == 0.0
    assert _iterate_decay(1e-3, "verlet", "centred", 0.0, steps=20000) > 10.0  # grows as (1 + s) per step


def test_verlet_steps_the_viscous_terms_at_the_midpoint_schemes_margin():
    """The viscous step limit of verlet is numerics.cfl_viscous h^2 / nu times s* / 2 (s* of the damping
    chosen): 0.0476 with the centred leapfrog and the filter 0.05, 0.475 with the lagged damping. Without it
    the lagged Couette run of test_couette_profile_matches_the_series_solution failed at its 462nd step, and
    configs/poiseuille.yaml with either damping within 0.05 s."""
    from sph_taichi.params import derive
    from sph_taichi.physics.integrators import decay_step_limit

    base = derive(load_scene(CONFIGS / "poiseuille.yaml"))
    # the lagged damping's s* has no closed form: the limit that test_each_integrator_keeps_a_decaying_mode_up_to_
    # its_limit brackets by iterating the scheme by hand (0.9502)
    lagged = decay_step_limit("verlet", "lagged", 0.05) / 2
    for damping, factor in (("centred", 2 * 0.05 / 1.05 / 2), ("lagged", lagged)):
        P = derive(load_scene(CONFIGS / "poiseuille.yaml", ["numerics.integrator=verlet",
                                                            f"numerics.verlet_damping={damping}"]))
        assert P.viscous_factor == pytest.approx(factor, abs=2e-4)
        assert P.dt_viscous == pytest.approx(base.dt_viscous * P.viscous_factor, rel=1e-12)
        assert P.dt_governing == "viscous"
    assert base.viscous_factor == 1.0
    # Euler steps every 40 reset a mode the leapfrog lets grow (the cycle alone would allow twice the step), so
    # the leapfrog's own limit holds
    from sph_taichi.physics.integrators import decay_step_limit, viscous_step_factor

    assert decay_step_limit("verlet", "centred", 0.05, 40) > 2.0 * decay_step_limit("verlet", "centred", 0.05)
    assert viscous_step_factor("verlet", "centred", 0.05, 40) == viscous_step_factor("verlet", "centred", 0.05)

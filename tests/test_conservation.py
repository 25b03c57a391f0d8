"""Conservation: phase masses, momentum without walls or gravity, energy of the integrator,
and bit-for-bit repeatability."""
import numpy as np
import pytest

from sph_taichi.config import load_scene, scene_from_dict
from sph_taichi.simulation import Simulation

from conftest import CONFIGS


def periodic_box(momentum: str, continuity: str = "eq6", n: int = 24, av: float = 0.0):
    scene = scene_from_dict({
        "dim": 2,
        "domain": {"min": [0, 0], "max": [1, 1], "periodic": [{"axis": "x"}, {"axis": "y"}]},
        "gravity": [0, 0],
        "phases": [{"name": "water", "rho0": 1000.0, "mu": 0.0}],
        "fluids": [{"phase": "water", "min": [0, 0], "size": [1, 1]}],
        "numerics": {"dx": 1.0 / n, "t_end": 1.0, "u_ref": 1.0, "momentum": momentum, "continuity": continuity,
                     "artificial_viscosity": av, "precision": "f64"},
    })
    return scene


def make_sim(scene, velocity_seed=0, amplitude=0.1):
    from sph_taichi.params import derive
    from sph_taichi.scene.build import build_particles

    params = derive(scene)
    particles = build_particles(scene, params)
    rng = np.random.default_rng(velocity_seed)
    particles.v[:] = amplitude * rng.standard_normal(particles.v.shape)
    return Simulation(scene, params, particles)


def totals(sim):
    snap = sim.snapshot()
    ph = sim.params.phases[0]
    v = snap["v"].astype(np.float64)
    momentum = ph.mass * v.sum(axis=0)
    kinetic = 0.5 * ph.mass * (v**2).sum()
    r = snap["rho"] / ph.rho0
    g = ph.gamma
    # internal energy of the Tait fluid: int_rho0^rho p / rho^2 drho per unit mass
    internal = ph.mass * np.sum(ph.B / ph.rho0 * (r ** (g - 1) / (g - 1) + 1 / r - g / (g - 1)))
    return momentum, kinetic + internal


@pytest.mark.parametrize("momentum,continuity", [("textbook", "eq6"), ("volume", "volume")])
def test_momentum_conserved_to_round_off(ti64, momentum, continuity):
    """Pairwise antisymmetric forms conserve total momentum exactly; in double precision the
    drift over 300 steps is round-off (1e-12 of sum m |v|). The total energy of the
    symplectic step stays within 0.2 % (it oscillates, it does not drift)."""
    scene = periodic_box(momentum, continuity)
    sim = make_sim(scene)
    p0, e0 = totals(sim)
    scale = sim.params.phases[0].mass * np.abs(sim.snapshot()["v"]).sum()
    for _ in range(300):
        dt, _ = sim.solver.next_dt()
        sim.solver.step(dt)
    p1, e1 = totals(sim)
    assert np.abs(p1 - p0).max() < 1e-12 * scale
    assert abs(e1 - e0) < 2e-3 * e0


def test_papers_momentum_form_is_conservative_only_to_density_variations(ti64):
    """Eq. 8 weighs a pair by m_b/rho_a on one side and m_a/rho_b on the other, so momentum
    changes by O(max |rho_a - rho_b| / rho); here (density variations ~1e-3) the drift stays
    below 1e-3 of sum m |v| over 300 steps."""
    scene = periodic_box("paper")
    sim = make_sim(scene)
    p0, _ = totals(sim)
    scale = sim.params.phases[0].mass * np.abs(sim.snapshot()["v"]).sum()
    for _ in range(300):
        dt, _ = sim.solver.next_dt()
        sim.solver.step(dt)
    p1, _ = totals(sim)
    assert np.abs(p1 - p0).max() < 1e-3 * scale


def test_phase_mass_exactly_constant_and_runs_repeat_bit_for_bit(ti32):
    """A dam break: no particle is lost or changes phase (mass = count x rho0 dx^d exactly),
    and a second run of the same scene gives identical arrays."""
    scene = load_scene(CONFIGS / "dam_break.yaml", ["numerics.dx=0.0146", "numerics.t_end=0.05"])

    def run():
        sim = Simulation(scene)
        masses = []
        summary = sim.run(progress=False, observers=(lambda s, snap: masses.append(s.diagnostics(snap, 0.0)),))
        snap = sim.snapshot()
        order = np.argsort(snap["id"])
        return summary, masses, {k: v[order] for k, v in snap.items()}

    s1, m1, a1 = run()
    s2, m2, a2 = run()
    assert s1["status"] == "ok" and s1["steps"] > 50
    assert len({row["mass_water"] for row in m1}) == 1
    assert s1["final"]["mass"]["water"]["exact"]
    for key in a1:
        np.testing.assert_array_equal(a1[key], a2[key])


@pytest.mark.parametrize("config, overrides, steps", [
    ("dam_break_obstacle_two_phase.yaml", ["numerics.dx=0.008"], 60),
    ("channel_inflow_outflow.yaml", ["numerics.dx=0.01"], 120),
])
def test_light_passes_serial_and_parallel_give_the_same_bits(ti32, config, overrides, steps):
    """runtime.light_passes only moves the binning, reorder, equation of state and kicks between
    the calling thread and the thread pool: the state after many steps (injection, deletion and
    two phases included) is the same bit for bit."""
    def run(mode):
        scene = load_scene(CONFIGS / config, [*overrides, "numerics.t_end=1", f"runtime.light_passes={mode}"])
        sim = Simulation(scene)
        assert sim.solver.serial_light == sim.solver.cells.serial == (mode == "serial")
        for _ in range(steps):
            sim.solver.step(sim.solver.next_dt()[0])
        st = sim.solver.state
        n = st.n_active
        arrays = {k: getattr(st, k).to_numpy()[:n] for k in ("x", "v", "rho", "p", "kind", "phase", "id")}
        return sim.solver.t, sim.counters(), arrays

    t_s, c_s, a = run("serial")
    t_p, c_p, b = run("parallel")
    assert t_s == t_p
    if "inflow" in config:  # the boundary regions did inject and delete in these steps
        assert c_s["inflow"][0] > 0 and c_s["outflow"][0] > 0
    for key in ("inflow", "outflow"):
        np.testing.assert_array_equal(c_s[key], c_p[key])
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def channel_box(momentum: str, n: int = 24, shift: float = 0.0):
    """Periodic along x only (with a shift in y across the seam), free along y (no walls, no
    gravity): the pair-once walk can run it."""
    return scene_from_dict({
        "dim": 2,
        "domain": {"min": [0, -0.5], "max": [1, 1.5], "periodic": [{"axis": "x", "shift": [0.0, shift]}]},
        "gravity": [0, 0],
        "phases": [{"name": "water", "rho0": 1000.0, "mu": 1.0e-3}],
        "fluids": [{"phase": "water", "min": [0, 0], "size": [1, 1]}],
        "numerics": {"dx": 1.0 / n, "t_end": 1.0, "u_ref": 1.0, "momentum": momentum,
                     "artificial_viscosity": 0.02, "precision": "f64", "background_pressure": 1000.0},
        "runtime": {"pair_walk": "once"},
    })


@pytest.mark.parametrize("momentum, shift", [("textbook", 0.0), ("hu_adams", 0.137)])
def test_pair_once_walk_gives_equal_and_opposite_pair_forces(ti64, momentum, shift):
    """With runtime.pair_walk once, a particle's part of a pair is written from the other end of the
    pair: for the antisymmetric momentum forms, with viscosity and artificial viscosity, total
    momentum must stay constant to round-off over 300 steps (across the periodic seam too, also
    one with a shift that is not a whole number of cells)."""
    sim = make_sim(channel_box(momentum, shift=shift))
    assert sim.solver.cells.shifted == (shift != 0.0)
    assert sim.solver.pair_once
    p0, _ = totals(sim)
    scale = sim.params.phases[0].mass * np.abs(sim.snapshot()["v"]).sum()
    for _ in range(300):
        sim.solver.step(sim.solver.next_dt()[0])
    p1, _ = totals(sim)
    assert np.abs(p1 - p0).max() < 1e-12 * scale


@pytest.mark.parametrize("config, overrides, steps", [
    ("dam_break.yaml", ["numerics.dx=0.008"], 40),
    ("poiseuille.yaml", ["numerics.sgs.enabled=true"], 40),
    # particle shifting: grad C and div r from both ends of a pair
    ("dam_break.yaml", ["numerics.dx=0.008", "numerics.shifting=6"], 40),
    # half-width link cells: 5 x 5 cells gathered, or each pair once in every third strip
    ("dam_break.yaml", ["numerics.dx=0.008", "numerics.link_cell_reach=2"], 40),
    # two phases and the wall clearance (the nearest wall surface merged from both ends); inflow,
    # outflow and the deletion of escaped air: the stepped channel's test below
    ("dam_break_obstacle_two_phase.yaml", ["numerics.dx=0.008"], 60),
])
def test_pair_once_and_gather_walks_give_the_same_flow(ti64, config, overrides, steps):
    """runtime.pair_walk changes only the order in which the momentum and continuity walks add a
    particle's pair terms (the continuity walk's mass modification and density diffusion in the
    two-phase scene): after many steps (walls; a periodic axis with the sub-grid viscosity; shifting; two phases
    with the wall clearance) the two walks agree to round-off in double precision, and so do the
    sums that the kick reads besides the acceleration (the wall clearance's distance and normal, the
    shifting gradient)."""
    def run(mode):
        scene = load_scene(CONFIGS / config, [*overrides, "numerics.t_end=1", "numerics.precision=f64",
                                              f"runtime.pair_walk={mode}"])
        sim = Simulation(scene)
        assert sim.solver.pair_once == (mode == "once")
        for _ in range(steps):
            sim.solver.step(sim.solver.next_dt()[0])
        st = sim.solver.state
        n = st.n_active
        keys = ["x", "v", "rho", "a", "id"] + [k for k in ("wall_sd", "wall_n", "grad_c")
                                              if getattr(st, k) is not None]
        return sim.solver.t, sim.counters(), {k: getattr(st, k).to_numpy()[:n] for k in keys}

    t_g, c_g, g = run("gather")
    t_o, c_o, o = run("once")
    assert c_g.keys() == c_o.keys()
    for key in c_g:
        np.testing.assert_array_equal(c_g[key], c_o[key])
    np.testing.assert_array_equal(g["id"], o["id"])
    assert abs(t_g - t_o) < 1e-12 * t_g
    if "wall_sd" in g:  # BIG where no wall is near, the same particles in both walks
        near = g["wall_sd"] < 1e29
        np.testing.assert_array_equal(near, o["wall_sd"] < 1e29)
        assert near.sum() > 10
        g["wall_sd"], o["wall_sd"] = g["wall_sd"][near], o["wall_sd"][near]
        g["wall_n"], o["wall_n"] = g["wall_n"][near], o["wall_n"][near]
    for key in g.keys() - {"id"}:
        scale = np.abs(g[key]).max()
        assert scale > 0, key
        assert np.abs(g[key] - o[key]).max() < 1e-9 * scale, key


def test_pair_once_and_gather_walks_agree_through_a_stepped_channels_stages(ti64):
    """The stepped channel: inflow, outflow and the deletion of escaped air (remove_escaped, whose
    wall fraction the pair-once walk writes from both ends), then the periodic stage with its
    shifted seam, the continuity walk's two phases and density diffusion each pair once too; the two
    walks agree to round-off in double precision."""
    def run(mode):
        scene = load_scene(CONFIGS / "stepped_channel_d025.yaml", [
            "numerics.dx=0.005", "numerics.t_end=0.03", "output.interval=0.01", "numerics.precision=f64",
            "boundaries.stages=[{t: 0.0, mode: open}, {t: 0.015, mode: periodic}]", f"runtime.pair_walk={mode}"])
        sim = Simulation(scene)
        summary = sim.run(progress=False)
        assert summary["status"] == "ok" and summary["pair_walk"] == mode
        assert sim.solver.cells.shifted  # the run ended in the periodic stage
        snap = sim.snapshot()
        order = np.argsort(snap["id"])
        return summary, sim.counters(), {k: v[order] for k, v in snap.items()}

    sg, cg, g = run("gather")
    so, co, o = run("once")
    assert sg["steps"] == so["steps"]
    assert cg.keys() == co.keys()
    for key in cg:
        np.testing.assert_array_equal(cg[key], co[key], err_msg=key)
    np.testing.assert_array_equal(g["id"], o["id"])
    for key in ("x", "v", "rho"):
        assert np.abs(g[key] - o[key]).max() < 1e-9 * np.abs(g[key]).max(), key

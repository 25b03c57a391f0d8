"""Physics against analytic solutions and published data, at resolutions small enough for CI.
The full-resolution comparisons are scripts/validate_*.py (docs/validation.md)."""
import math

import numpy as np
import pytest

from sph_taichi.analysis import front_error, read_reference_csv, row_profile, surge_front
from sph_taichi.config import load_scene
from sph_taichi.simulation import Simulation
from sph_taichi.state import WALL

from conftest import CONFIGS, data_file


def test_hydrostatic_tank_settles_to_rho_g_depth(ti32):
    """Adami et al.'s tank (H = 0.9, g = 1, c0 = 10 sqrt(gH)) at 18 particles over the depth.

    Pressure, averaged over each lattice row, within 2 % of rho0 g H of rho0 g (H - y) at
    t = 3 s and 4 s. Speed bound: the initial lattice is an SPH equilibrium only to the
    discretisation error of the pressure gradient, about 1 % of rho0 g H; the acoustic
    response to such a pressure error is dv = dp / (rho0 c0) ~ 0.01 g H / c0 (1e-3 m/s here).
    We require max |v| < 0.02 g H / c0, twice that estimate: a mis-set wall pressure (no
    hydrostatic term, say) or a growing instability exceeds it by orders of magnitude.
    """
    scene = load_scene(CONFIGS / "hydrostatic.yaml", ["numerics.dx=0.05", "numerics.t_end=4", "output.interval=1"])
    H, g, rho0 = 0.9, 1.0, 1000.0
    checks = []

    def observe(sim, snap):
        if sim.t < 2.99:
            return
        fluid = snap["kind"] == 0
        y, p = row_profile(snap["x"][fluid, 1], snap["p"][fluid], sim.params.dx)
        err = np.abs(p - rho0 * g * (H - y)) / (rho0 * g * H)
        speed = np.linalg.norm(snap["v"][fluid], axis=1).max()
        checks.append((sim.t, err.max(), speed, sim.params.c0))

    summary = Simulation(scene).run(progress=False, observers=(observe,))
    assert summary["status"] == "ok"
    assert len(checks) == 2
    for t, err, speed, c0 in checks:
        assert err < 0.02, f"t = {t}: pressure error {err:.4f} of rho g H"
        assert speed < 0.02 * g * H / c0, f"t = {t}: max speed {speed:.3g} m/s"


def test_poiseuille_profile_matches_the_series_solution(ti32):
    """Start-up Poiseuille flow (configs/poiseuille.yaml, 40 particles across): the row-averaged
    velocity within 3 % of the centreline value of the series solution (the shared table)
    at tau = nu t / L^2 = 0.225 and 1.0."""
    table = read_reference_csv(data_file("poiseuille_series_solution_nondim.csv"))
    scene = load_scene(CONFIGS / "poiseuille.yaml", ["output.interval=0.0025"])
    L, nu, F = 1e-3, 1e-6, 2e-4
    vref = F * L * L / (8 * nu)
    errors = {}

    def observe(sim, snap):
        for tau, column in ((0.225, "vstar_tau_0.225"), (1.0, "vstar_tau_1.0")):
            if abs(sim.t - tau) < 1e-9:
                fluid = snap["kind"] == 0
                y, u = row_profile(snap["x"][fluid, 1], snap["v"][fluid, 0] / vref, sim.params.dx)
                exact = np.interp(y / L, table["eta_y_over_L"], table[column])
                errors[tau] = np.abs(u - exact).max() / exact.max()

    summary = Simulation(scene).run(progress=False, observers=(observe,))
    assert summary["status"] == "ok"
    assert set(errors) == {0.225, 1.0}
    for tau, err in errors.items():
        assert err < 0.03, f"tau = {tau}: profile error {err:.4f} of the peak"


COUETTE_VARIANTS = {
    "pair walk once": [],
    # the gather walk, and a second phase declared (none of its particles) so that the walls are extrapolated
    # per phase (Solver._wall_multi)
    "gather, two phases": ["runtime.pair_walk=gather",
                           "phases=[{name: water, rho0: 1000.0, mu: 1.0e-3}, {name: air, rho0: 1.0, mu: 1.8e-5}]"],
    # one walk per step (the pair-once terms), the walls left alone by its update; at cfl_viscous 0.125 without
    # the integrator's factor of 0.475 it failed at step 462
    "verlet, lagged damping": ["numerics.integrator=verlet", "numerics.verlet_damping=lagged"],
}


@pytest.mark.parametrize("variant", list(COUETTE_VARIANTS))
def test_couette_profile_matches_the_series_solution(ti32, variant):
    """Start-up Couette flow (configs/couette.yaml, 40 particles across; the upper plate slides at V0 and
    its particles stay put): the row-averaged velocity within 1 % of V0 of the series solution (the shared
    table) at tau = 0.045, 0.225 and 1.0. The config's run gave 0.12, 0.06 and 0.05 %. A wall velocity left
    out of the no-slip mirror (2 u_w - v_f) or of the walls would leave the fluid at rest, and u_w - v_f
    would halve the profile."""
    table = read_reference_csv(data_file("couette_series_solution_nondim.csv"))
    scene = load_scene(CONFIGS / "couette.yaml", ["output.interval=0.0025", "numerics.t_end=1.0",
                                                  *COUETTE_VARIANTS[variant]])
    L, V0 = 1e-3, 2.5e-5
    errors, walls = {}, []

    def observe(sim, snap):
        wall = snap["kind"] == WALL
        walls.append((snap["id"][wall], snap["x"][wall], snap["v"][wall]))
        for tau, column in ((0.045, "vstar_tau_0.045"), (0.225, "vstar_tau_0.225"), (1.0, "vstar_tau_1.0")):
            if abs(sim.t - tau) < 1e-9:
                fluid = snap["kind"] == 0
                y, u = row_profile(snap["x"][fluid, 1], snap["v"][fluid, 0] / V0, sim.params.dx)
                exact = np.interp(y / L, table["eta_y_over_L"], table[column])
                errors[tau] = np.abs(u - exact).max()

    sim = Simulation(scene)
    assert sim.solver.moving_walls and sim.solver.pair_once == (variant != "gather, two phases")
    assert (sim.solver.n_phases > 1) == (variant == "gather, two phases")
    assert sim.solver.verlet == variant.startswith("verlet")
    summary = sim.run(progress=False, observers=(observe,))
    assert summary["status"] == "ok"
    assert set(errors) == {0.045, 0.225, 1.0}
    for tau, err in errors.items():
        assert err < 0.01, f"tau = {tau}: profile error {err:.4f} of V0"
    (id0, x0, v0), (id1, x1, v1) = walls[0], walls[-1]
    o0, o1 = np.argsort(id0), np.argsort(id1)
    np.testing.assert_array_equal(x0[o0], x1[o1])  # the plates' particles stay where they are
    np.testing.assert_array_equal(v0[o0], v1[o1])  # and keep their velocity
    sliding = x1[o1][:, 1] > L
    assert sliding.any() and (~sliding).any()
    np.testing.assert_allclose(v1[o1][sliding], [[V0, 0.0]] * int(sliding.sum()), rtol=1e-6)
    assert not np.any(v1[o1][~sliding])


def test_two_phase_couette_flow_reaches_the_two_layer_steady_profile(ti32):
    """configs/couette_two_phase.yaml (water under air at 1000:1, mu 1e-3 and 1e-5 Pa s, 40 particles across) at
    t = 0.5 s against the steady two-layer profile: within 1 % of V0 everywhere (measured 0.27 %, in the first
    row of air) and, in the water, whose interface moves at only 0.0099 V0, within 10 % of that speed
    (measured 1 %). Eq. 9's harmonic mean of mu carries the stress across the interface; an arithmetic mean
    would couple the layers far more stiffly."""
    from sph_taichi.analysis import couette_two_layer

    scene = load_scene(CONFIGS / "couette_two_phase.yaml", ["numerics.t_end=0.5"])
    L, V0, depth, mu_w, mu_a = 1e-3, 2.5e-5, 5e-4, 1e-3, 1e-5
    last = {}

    def observe(sim, snap):
        fluid = snap["kind"] == 0
        last["profile"] = row_profile(snap["x"][fluid, 1], snap["v"][fluid, 0], sim.params.dx)
        last["t"] = sim.t

    sim = Simulation(scene)
    assert sim.solver.n_phases == 2 and sim.solver.moving_walls
    summary = sim.run(progress=False, observers=(observe,))
    assert summary["status"] == "ok" and abs(last["t"] - 0.5) < 1e-9
    y, u = last["profile"]
    exact = couette_two_layer(y, depth, mu_w, mu_a, L, V0)
    err = np.abs(u - exact)
    assert err.max() < 0.01 * V0, f"largest error {err.max() / V0:.4f} V0 at y = {y[err.argmax()]:.3g} m"
    water = y < depth
    u_interface = couette_two_layer(depth, depth, mu_w, mu_a, L, V0)
    assert err[water].max() < 0.1 * u_interface, f"water: {err[water].max() / u_interface:.3f} of its top speed"


@pytest.mark.parametrize("shifting", [6.0, 0.0], ids=["shifted (shipped)", "unshifted"])
def test_lid_driven_cavity_centre_lines_follow_ghia(ti32, shifting):
    """configs/lid_driven_cavity.yaml (Re = 100) at 25 particles across to t = 10 s: the centre-line velocities
    (Shepard interpolation, averaged over the frames of 8 to 10 s) against Ghia, Ghia and Shin (1982). As
    shipped (shifting A = 6) the RMS over their 30 inner points was 0.025 U and the least v -0.243 U (Ghia
    -0.245); unshifted 0.047 U and -0.195 U (20 % weak). Bounds: RMS below 0.05 U and the least v within 15 %
    of Ghia's shipped, RMS below 0.1 U unshifted. A lid that did not drive the flow would give an RMS of 0.31 U
    (that of Ghia's profiles themselves)."""
    from sph_taichi.analysis import GHIA, shepard_velocity
    from sph_taichi.physics.kernels import get_kernel

    G = GHIA[100]
    scene = load_scene(CONFIGS / "lid_driven_cavity.yaml", ["numerics.dx=0.04", "numerics.t_end=10",
                                                             f"numerics.shifting={shifting}", "probes=[]"])
    f = get_kernel("cubic_spline").f_np
    on_u = np.stack([np.full(17, 0.5), G["y"]], axis=1)
    on_v = np.stack([G["x"], np.full(17, 0.5)], axis=1)
    us, vs = [], []

    def observe(sim, snap):
        if sim.t >= 8.0 - 1e-9:
            fluid = snap["kind"] == 0
            x, v = snap["x"][fluid].astype(float), snap["v"][fluid].astype(float)
            vol = sim.params.phases[0].mass / snap["rho"][fluid].astype(float)
            us.append(shepard_velocity(x, v, vol, on_u, sim.params.h, f)[:, 0])
            vs.append(shepard_velocity(x, v, vol, on_v, sim.params.h, f)[:, 1])

    summary = Simulation(scene).run(progress=False, observers=(observe,))
    assert summary["status"] == "ok" and len(us) == 5
    u, v = np.mean(us, axis=0), np.mean(vs, axis=0)
    dev = np.concatenate([(u - G["u"])[1:-1], (v - G["v"])[1:-1]])
    rms = float(np.sqrt(np.mean(dev**2)))
    if shifting > 0:
        assert rms < 0.05, f"RMS {rms:.4f} U"
        assert abs(v.min() / G["v"].min() - 1.0) < 0.15, f"least v {v.min():.4f} U"
    else:
        assert rms < 0.1, f"RMS {rms:.4f} U"


def test_dam_break_front_follows_martin_and_moyce(ti32):
    """Surge front of configs/dam_break.yaml at 16 particles across the column (dx = a/16).

    Tolerance: RMS relative error of Z = x/a over Table 2 (0.8 <= T <= 3.3) below 5 % once the
    best time shift in [0, 0.5] is applied, and below 15 % without it. The experiment's front
    marks are 0.111 a apart and its gate release delays the start, so SPH fronts run 5-10 %
    ahead unshifted (../shared/data/README.md); at this resolution the front is known to dx/a
    = 6 % of a, about 3 % of Z at Z = 2. A wrong wall pressure, missing gravity term or a
    kernel normalisation error moves the front by far more than these bounds.
    """
    table = read_reference_csv(data_file("martin_moyce_1952_n2_2_a2.25in_front_table2.csv"))
    a = 0.146
    scene = load_scene(CONFIGS / "dam_break.yaml",
                       [f"numerics.dx={a / 16}", "numerics.t_end=0.3", "output.interval=0.005"])
    times, fronts = [], []

    def observe(sim, snap):
        times.append(sim.t)
        fronts.append(surge_front(snap, sim.params.dx))

    summary = Simulation(scene).run(progress=False, observers=(observe,))
    assert summary["status"] == "ok"
    res = front_error(times, fronts, a, table=table, max_shift=0.5)
    assert res["rms_shifted"] < 0.05, res["rms_shifted"]
    assert 0.0 <= res["shift"] <= 0.5
    assert res["rms"] < 0.15, res["rms"]
    assert math.isclose(times[-1], 0.3)


def test_dam_break_water_stays_out_of_the_wall_layers(ti32):
    """No fluid particle centre more than dx/4 behind a wall surface of the dam-break tank.

    At a/dx = 40 particles at the top of the collapsing column, next to the back wall, are at
    slightly negative pressure (tens of Pa below zero) at t ~ 0.17 s. Without the clip of
    fluid-wall pair pressures at the background pressure the pair pulls them into the wall
    layers, where the extrapolated wall pressure is about zero and nothing pushes them back;
    this test failed then (and a particle later crossed the far wall, exit 3).
    """
    a = 0.146
    scene = load_scene(CONFIGS / "dam_break.yaml",
                       [f"numerics.dx={a / 40}", "numerics.t_end=0.2", "output.interval=0.01"])
    lo, size = np.array(scene.solids[0].min), np.array(scene.solids[0].size)
    inside = []

    def observe(sim, snap):
        x = snap["x"][snap["kind"] == 0]
        margin = 0.25 * sim.params.dx
        bad = (x[:, 0] < lo[0] - margin) | (x[:, 0] > lo[0] + size[0] + margin) | (x[:, 1] < lo[1] - margin)
        if bad.any():
            inside.append((sim.t, x[bad].tolist()))

    summary = Simulation(scene).run(progress=False, observers=(observe,))
    assert summary["status"] == "ok"
    assert not inside, f"t = {inside[0][0]:.3f} s: fluid inside a wall at {inside[0][1]}"

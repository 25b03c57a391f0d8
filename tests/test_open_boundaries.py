"""Open boundaries: injection and deletion on the capacity-and-count state, mass bookkeeping,
the shifted periodic stepped channel, stages, and probes."""
import csv
import math

import numpy as np
import pytest

from sph_taichi.config import load_scene, scene_from_dict
from sph_taichi.params import derive
from sph_taichi.physics.eos import tait_pressure_np
from sph_taichi.scene.build import build_particles
from sph_taichi.scene.geometry import Steps
from sph_taichi.simulation import Simulation
from sph_taichi.state import FLUID, INFLOW, OUTFLOW, REMOVED, WALL

from conftest import CONFIGS


def raw(sim):
    st = sim.solver.state
    n = st.n_active
    return {k: getattr(st, k).to_numpy()[:n] for k in ("x", "kind", "phase", "id")}


def test_injection_and_deletion_keep_ids_unique_arrays_compact_and_mass_booked(ti32):
    scene = load_scene(CONFIGS / "channel_inflow_outflow.yaml", ["numerics.dx=0.01", "numerics.t_end=1"])
    sim = Simulation(scene)
    solver = sim.solver
    start = raw(sim)
    n_fluid0 = int(np.sum(start["kind"] == FLUID))
    max_id0 = int(start["id"].max())
    rows = solver.n_rows
    prev, dropped = start, 0
    for step in range(400):
        solver.step(solver.next_dt()[0])
        a = raw(sim)  # the active range [0, n)
        assert solver.state.n_active <= solver.capacity
        assert len(np.unique(a["id"])) == len(a["id"])
        assert set(np.unique(a["kind"])) <= {FLUID, WALL, INFLOW, OUTFLOW, REMOVED}
        # the particles that the step before marked (kind REMOVED, still in the active range) are gone after
        # this step's binning, and nothing else is: the active range lost exactly those and gained the new ids
        marked = prev["id"][prev["kind"] == REMOVED]
        assert not np.any(np.isin(marked, a["id"])), step
        assert np.all(np.isin(prev["id"][prev["kind"] != REMOVED], a["id"])), step
        new = int(np.sum(~np.isin(a["id"], prev["id"])))
        assert len(a["id"]) == len(prev["id"]) - len(marked) + new, step
        dropped += len(marked)
        prev = a
    assert dropped > 0
    c = sim.counters()
    n_fluid = int(np.sum(a["kind"] == FLUID))
    # every change of the main region's fluid is a crossing counted at a boundary
    assert n_fluid == n_fluid0 + c["inflow"][0] - c["outflow"][0]
    # injection: each row gets one particle per dx the lattice advances (U t / dx, +-1)
    injected = int(np.sum(a["id"] > max_id0))
    expected = rows * 0.5 * solver.t / 0.01
    deleted = c["outflow"][0]  # outflow particles deleted so far are gone from the arrays
    assert abs(injected + 0 - expected) <= rows + 1
    assert c["inflow"][0] > 0 and deleted > 0
    ids_alive = a["id"][a["kind"] != REMOVED]
    assert len(ids_alive) == len(np.unique(ids_alive))


@pytest.mark.parametrize("region", [INFLOW, OUTFLOW])
def test_a_region_particle_gone_non_finite_stops_the_run_naming_it(ti32, region):
    """An inflow or outflow particle whose velocity is NaN: the guard names it (before, an outflow one was kept
    for ever, neither leaving nor limiting the step, and the step itself became NaN)."""
    from sph_taichi.solver import Unstable

    scene = load_scene(CONFIGS / "channel_inflow_outflow.yaml", ["numerics.dx=0.01", "numerics.t_end=1"])
    sim = Simulation(scene)
    solver, st = sim.solver, sim.solver.state
    n = st.n_active
    kind, v, ids = st.kind.to_numpy(), st.v.to_numpy(), st.id.to_numpy()
    k = int(np.flatnonzero(kind[:n] == region)[0])
    v[k] = [math.nan, 0.0]
    st.v.from_numpy(v)
    with pytest.raises(Unstable) as err:
        solver.step(solver.next_dt()[0])
    assert err.value.info["id"] == int(ids[k]) and "non-finite value" in err.value.info["reason"], err.value.info


def test_an_outflow_particle_carried_back_upstream_is_fluid_again(ti32):
    """A backflow at the outlet plane: an outflow particle that moves back upstream of it becomes fluid of the
    main region (before, it went on as an outflow particle at its fixed velocity through the main region, a
    ghost that nothing integrated), with no acceleration for its first kick (none was computed for it as an
    outflow particle), and the outflow count goes down by one, so the main region's water is still its start plus
    what crossed in less what crossed out."""
    scene = load_scene(CONFIGS / "channel_inflow_outflow.yaml", ["numerics.dx=0.01", "numerics.t_end=1",
                                                                 "boundaries.outflow.velocity=keep"])
    sim = Simulation(scene)
    solver, st = sim.solver, sim.solver.state
    n = st.n_active
    kind, x, v, ids = st.kind.to_numpy(), st.x.to_numpy(), st.v.to_numpy(), st.id.to_numpy()
    x0 = scene.boundaries.outflow.min[0]
    out = np.flatnonzero(kind[:n] == OUTFLOW)
    k = int(out[np.argmin(x[out, 0])])  # the first column past the plane, 0.5 dx downstream of it
    v[k] = [-0.5, 0.0]
    st.v.from_numpy(v)
    n_fluid0 = int(np.sum(kind[:n] == FLUID))
    crossed_at = None
    for step in range(200):
        solver.step(solver.next_dt()[0])
        a = raw(sim)
        j = int(np.flatnonzero(a["id"] == ids[k])[0])
        if crossed_at is None and a["x"][j, 0] < x0:
            crossed_at = step
            # its first kick as fluid without an acceleration (the momentum walk left it out as an outflow particle)
            assert np.all(st.a.to_numpy()[j] == 0.0), st.a.to_numpy()[j]
        if crossed_at is not None:
            assert a["kind"][j] == FLUID, (step, a["x"][j])
            if step > crossed_at + 5:
                break
        c = sim.counters()
        assert np.sum(a["kind"] == FLUID) == n_fluid0 + c["inflow"][0] - c["outflow"][0], step
    assert crossed_at is not None


def test_the_continuity_walk_sees_outflow_particles_halfway_along_the_move_they_made(ti64):
    """x^{n+1/2} of the continuity walk is halfway between a particle's positions before and after the step, for
    the fluid and for the outflow particles whose velocity the zero-gradient outlet sets (before, their midpoint
    was taken back along the velocity the outlet had just given them, not the one they moved with)."""
    scene = load_scene(CONFIGS / "channel_inflow_outflow.yaml", ["numerics.dx=0.01", "numerics.t_end=1",
                                                                 "numerics.precision=f64"])
    sim = Simulation(scene)
    solver, st = sim.solver, sim.solver.state
    for _ in range(3):
        solver.step(solver.next_dt()[0])
    n = st.n_active
    before = dict(zip(st.id.to_numpy()[:n], st.x.to_numpy()[:n]))
    v_before = dict(zip(st.id.to_numpy()[:n], st.v.to_numpy()[:n]))
    solver.step(solver.next_dt()[0])
    n = st.n_active
    ids, kind, x, x_mid, v = (getattr(st, k).to_numpy()[:n] for k in ("id", "kind", "x", "x_mid", "v"))
    checked = {FLUID: 0, OUTFLOW: 0}
    x0 = scene.boundaries.outflow.min[0]
    for i in range(n):
        if kind[i] in checked and ids[i] in before:
            np.testing.assert_allclose(x_mid[i], 0.5 * (before[ids[i]] + x[i]), rtol=0, atol=1e-14)
            checked[kind[i]] += 1
    set_by_outlet = [i for i in range(n) if kind[i] == OUTFLOW and x[i, 0] < x0 + 2 * solver.params.h
                     and ids[i] in v_before and np.any(v[i] != v_before[ids[i]])]
    assert checked[FLUID] > 100 and checked[OUTFLOW] > 10 and len(set_by_outlet) > 5, (checked, len(set_by_outlet))


def test_inflow_injects_water_below_the_depth_and_air_above_it_at_the_profile_speed(ti32):
    """The flat channel's inflow region on a floor raised by 2 cm (so that a height above the region's floor is
    not one above y = 0), 0.08 m high, with water 0.05 m deep under air (boundaries.inflow.air_phase) and the
    profile u = U (1/2 + y/d) (mean U over the depth), dx = 1 cm: 5 water rows at 0.3 ... 0.7 m/s and 3
    air rows, which move at the surface speed u(d) = 0.75 m/s. To t = 0.085 s, before an
    injected particle reaches the main region: every inflow particle, the injected ones too, is water below
    the depth and air above it, on its row's height, at its row's speed; each row got a particle for every dx
    that its lattice advanced (u t / dx of them, less than one short), dx apart along x."""
    U, d, dx = 0.5, 0.05, 0.01
    scene = load_scene(CONFIGS / "channel_inflow_outflow.yaml", [
        f"numerics.dx={dx}", "numerics.t_end=1", "phases.1={name: air, rho0: 1.0, mu: 1.8e-5}",
        "boundaries.inflow.min=[-0.1, 0.02]", "boundaries.inflow.size=[0.1, 0.08]", "boundaries.inflow.air_phase=air",
        "solids.1={type: box, name: sill, min: [-0.15, 0.0], size: [0.15, 0.02]}",
        "boundaries.inflow.profile=U*(0.5 + y/d)", "numerics.momentum=hu_adams", "numerics.mass_modification=light",
        "numerics.guard.remove_escaped=[air]"])
    sim = Simulation(scene)
    solver = sim.solver
    y0, x1 = scene.boundaries.inflow.min[1], scene.boundaries.inflow.min[0] + scene.boundaries.inflow.size[0]
    start = sim.snapshot()
    max_id0 = int(start["id"].max())
    seen, fresh = max_id0, 0
    while solver.t < 0.085:
        solver.step(solver.next_dt()[0])
        # a particle injected in this step has its row's pressure already (its slot held another's)
        now = sim.snapshot()
        born = now["id"] > seen
        fresh += int(born.sum())
        for k, ph in enumerate(sim.params.phases):
            sel = born & (now["phase"] == k)
            np.testing.assert_allclose(now["p"][sel], tait_pressure_np(now["rho"][sel], ph.rho0, ph.B, ph.gamma,
                                                                       sim.params.background_pressure),
                                       rtol=1e-4, atol=1e-5 * ph.B)
        seen = max(seen, int(now["id"].max()))
    assert fresh > 0
    snap = sim.snapshot()
    new = snap["id"] > max_id0
    assert np.all(snap["kind"][new] == INFLOW) and np.all(snap["x"][new, 0] < x1)
    rows = (np.arange(8) + 0.5) * dx  # heights above the region's floor
    speed = U * (0.5 + np.minimum(rows, d) / d)  # the air rows at the surface speed u(d)
    for initial, (src, sel) in ((True, (start, start["kind"] == INFLOW)), (False, (snap, new))):
        x, v, phase = src["x"][sel], src["v"][sel], src["phase"][sel]
        row = np.rint((x[:, 1] - y0) / dx - 0.5).astype(int)
        np.testing.assert_allclose(x[:, 1] - y0, rows[row], rtol=0, atol=1e-6)
        assert set(row) == set(range(8))  # every row has particles, the injected ones too
        np.testing.assert_array_equal(phase, np.where(rows[row] < d, 0, 1))  # water, air
        np.testing.assert_allclose(v[:, 0], speed[row], rtol=1e-6)
        np.testing.assert_array_equal(v[:, 1], 0.0)
        if not initial:
            count = np.bincount(row, minlength=8)
            lag = speed * solver.t / dx - count
            assert np.all((lag >= 0) & (lag < 1)), (count, speed * solver.t / dx)
            for r in range(8):  # two or more in each row
                np.testing.assert_allclose(np.diff(np.sort(x[row == r, 0])), dx, rtol=1e-4)


def test_capacity_overflow_stops_with_a_message(ti32):
    scene = load_scene(CONFIGS / "channel_inflow_outflow.yaml",
                       ["numerics.dx=0.01", "numerics.t_end=1", "boundaries.outflow=null", "fluids.0.size=[0.6,0.05]",
                        "solids.1={type: box, min: [0.6, -0.02], size: [0.03, 0.17]}"])
    params = derive(scene)
    n = len(build_particles(scene, params))
    scene = load_scene(CONFIGS / "channel_inflow_outflow.yaml",
                       ["numerics.dx=0.01", "numerics.t_end=1", f"numerics.capacity={n + 3}",
                        "boundaries.outflow=null", "fluids.0.size=[0.6,0.05]",
                        "solids.1={type: box, min: [0.6, -0.02], size: [0.03, 0.17]}"])
    summary = Simulation(scene).run(progress=False)
    assert summary["status"] == "capacity"
    assert "numerics.capacity" in summary["message"] and str(n + 3) in summary["message"]


def test_steady_channel_mass_and_fluxes(ti32):
    """configs/channel_inflow_outflow.yaml at 10 particles over the depth: after 0.5 s of start-up
    the main region's water mass stays within 1 % and the mass fluxes in and out agree within 2 %;
    the particle count in the 3 dx next to each region edge, relative to the interior's mean
    count over 3 dx: no pile-up or hole that lasts (its mean over the frames within three times
    the spread of the interior columns' own means, and at least 2 %) and none in any frame as
    large as a whole lattice column (a third of the 3 dx)."""
    scene = load_scene(CONFIGS / "channel_inflow_outflow.yaml", ["numerics.dx=0.005", "numerics.t_end=1.5",
                                                                 "output.interval=0.05"])
    rows, columns = [], []

    def observe(sim, snap):
        rows.append(sim.diagnostics(snap, 0.0))
        if sim.t >= 0.5:
            x = snap["x"][snap["kind"] == FLUID]
            w = 3 * sim.params.dx
            count = lambda x0: np.sum((x[:, 0] >= x0) & (x[:, 0] < x0 + w))  # noqa: E731
            interior = np.array([count(x0) for x0 in np.arange(0.2, 0.4, w)])
            columns.append(np.array([count(0.0), count(0.6 - w), *interior]) / interior.mean() - 1)

    summary = Simulation(scene).run(progress=False, observers=(observe,))
    assert summary["status"] == "ok"
    late = [r for r in rows if r["t"] >= 0.5 - 1e-9]
    mass = np.array([r["mass_water"] for r in late])
    assert (mass.max() - mass.min()) / mass.mean() < 0.01
    t = np.array([r["t"] for r in late])
    q_in = np.polyfit(t, [r["inflow_water"] for r in late], 1)[0]
    q_out = np.polyfit(t, [r["outflow_water"] for r in late], 1)[0]
    assert q_in == pytest.approx(1000 * 0.5 * 0.05, rel=1e-3)  # rho U A, to the lattice
    assert abs(q_out - q_in) / q_in < 0.02
    dev = np.array(columns)  # frames x (inlet column, outlet column, interior columns)
    lasting = dev.mean(axis=0)
    bound = max(0.02, 3 * lasting[2:].std())
    assert np.all(np.abs(lasting[:2]) < bound), (lasting[:2], bound)
    assert np.abs(dev[:, :2]).max() < 1 / 3, dev[:, :2]


def tilted_channel(extra=()):
    """The stepped channel's main region alone, periodic with its shift, water only, with the wall
    clearance. The config's domain ends at y = 0.2 m; a particle that leaves the downstream face
    re-enters 0.1 m higher, so here, with 12 cm of coarse water sloshing down the steps, a splash of
    8 cm at that face left the domain through the top: in 2 of 24 variants that only change the
    rounding (f32 / f64, fast math on / off, the two momentum walks, CFL 0.19 / 0.2 / 0.21), at
    t = 0.19 and 0.28 s. With the top at 0.4 m all 24 ran to the end. The height of the domain is
    not what this scene tests."""
    return load_scene(CONFIGS / "stepped_channel_d080.yaml", [
        "domain.max=[0.35, 0.4]",
        "boundaries={}", "air=null", "probes=[]", "phases=[{name: water, rho0: 1000.0, mu: 1.0e-3}]",
        "numerics.guard.remove_escaped=[]",
        "fluids=[{phase: water, min: [0.0, -0.1], size: [0.35, 0.12]}]", "numerics.dx=0.0125",
        "numerics.t_end=0.3", "numerics.momentum=paper", "numerics.mass_modification=none",
        "numerics.density_diffusion=0.0", "numerics.wall_clearance=0.25", *extra])


def test_tilted_periodic_channel_conserves_mass_exactly(ti32):
    scene = tilted_channel()
    sim = Simulation(scene)
    ids0 = raw(sim)
    x0 = dict(zip(ids0["id"], ids0["x"][:, 0]))
    summary = sim.run(progress=False)
    assert summary["status"] == "ok"
    assert summary["final"]["mass"]["water"]["exact"]
    a = raw(sim)
    fluid = a["kind"] == FLUID
    lo, hi = scene.domain.min[0], scene.domain.max[0]
    assert np.all((a["x"][fluid, 0] >= lo) & (a["x"][fluid, 0] < hi))
    # water has gone through the seam: some particles re-entered upstream (x decreased)
    jumped = [i for i, x in zip(a["id"][fluid], a["x"][fluid, 0]) if x < x0[i] - 0.1]
    assert len(jumped) > 0


def test_a_particle_lost_past_a_shifted_seam_is_explained(ti32):
    """A particle outside the domain just past a periodic seam with a shift: the instability message
    says that the crossing moved it and which side of the domain needs the room; elsewhere it does not."""
    sim = Simulation(tilted_channel(["domain.max=[0.35, 0.2]"]))
    solver = sim.solver
    i = int(np.nonzero(solver.state.kind.to_numpy()[: solver.state.n_active] == FLUID)[0][0])
    h = solver.params.h

    def message(x):
        solver.state.x[i] = x
        return solver._describe_bad(i)[0]

    up = message([0.2 * h, 0.29])  # re-entered at the min face, moved up by the shift (0, 0.1)
    assert "left the domain along y just after crossing the periodic seam along x" in up
    assert "+0.1 m along y" in up and "domain.max along y" in up
    down = message([0.35 - 0.2 * h, -0.3])  # crossed the min face backwards: moved down
    assert "-0.1 m along y" in down and "domain.min along y" in down
    middle = message([0.17, 0.29])
    assert "left the domain along y" in middle and "seam" not in middle


def test_steps_walls_repeat_across_the_shifted_seam():
    dx, s, tread = 0.005, 0.05, 0.175
    t = 3 * dx
    steps = Steps([0.0, 0.0], s, tread, 6, 0.3, 0.3, t, "steps")
    w = steps.wall_points(dx, t)
    L, dz = 2 * tread, 2 * s
    key = lambda p: {tuple(np.round(q / dx, 6)) for q in p}  # noqa: E731
    band = 2.6 * dx
    a = w[(w[:, 0] >= tread) & (w[:, 0] < tread + band)]
    b = w[(w[:, 0] >= tread + L) & (w[:, 0] < tread + L + band)]
    assert len(a) > 0 and key(a) == key(b + np.array([-L, dz]))


def test_stages_switch_from_open_to_periodic(ti32, capsys):
    scene = load_scene(CONFIGS / "stepped_channel_d080.yaml", [
        "numerics.dx=0.0125", "numerics.t_end=0.08", "boundaries.stages.1.t=0.04", "probes.0.every=5",
        "probes.0.average=[0.0, 0.08]", "air.band_h=2"])
    sim = Simulation(scene)
    summary = sim.run(progress=True)  # stderr is not a terminal here: progress lines, and one at the switch
    assert summary["status"] == "ok", summary["message"]
    assert [e["stage"] for e in summary["stages"]] == ["periodic"]
    lines = capsys.readouterr().err.splitlines()  # a line of its own, the first or between the progress lines
    assert any(line.startswith("stage periodic from t = 0.04 s: a solver of its own (its kernels compile the first "
                               "time") for line in lines), lines
    a = raw(sim)
    assert not np.any(np.isin(a["kind"], [INFLOW, OUTFLOW]))
    lo, hi = scene.domain.min[0], scene.domain.max[0]
    assert np.all((a["x"][:, 0] >= lo) & (a["x"][:, 0] < hi))
    assert sim.probes.probes[0].count == len(sim.probes.probes[0].times) > 0


def probe_scene(velocity_gradient: float):
    scene = scene_from_dict({
        "dim": 2, "domain": {"min": [0, 0], "max": [1, 1], "periodic": [{"axis": "x"}, {"axis": "y"}]},
        "gravity": [0, 0], "phases": [{"name": "water", "rho0": 1000.0, "mu": 1e-3}],
        "fluids": [{"phase": "water", "min": [0, 0], "size": [1, 1], "pressure": "zero"}],
        "probes": [{"name": "line", "line": [[0.31, 0.2], [0.31, 0.8]], "n": [13]}],
        "numerics": {"dx": 0.02, "t_end": 1.0, "u_ref": 1.0, "precision": "f64"},
    })
    params = derive(scene)
    particles = build_particles(scene, params)
    particles.v[:, 0] = velocity_gradient * particles.x[:, 1]
    return scene, params, particles


def test_probe_on_a_lattice_at_rest_reads_rest_density_and_no_velocity(ti64):
    scene, params, particles = probe_scene(0.0)
    sim = Simulation(scene, params, particles)
    sim.probes.sample(sim)
    values = sim.probes.probes[0].samples[0]
    np.testing.assert_array_equal(values[:, :2], 0.0)
    # partition of unity of the cubic spline at h/dx = 1.3: within 0.5 %
    assert np.all(np.abs(values[:, 2] / 1000.0 - 1.0) < 0.005)
    assert np.all(np.abs(values[:, 3] - 1.0) < 0.005)


def test_probe_reads_a_linear_velocity_field(ti64):
    """u = G y: Eq. 14 returns G y at the point to kernel accuracy (0.5 % partition error and a
    first moment that vanishes on the symmetric lattice): within 1 % of G y_max."""
    G = 2.0
    scene, params, particles = probe_scene(G)
    sim = Simulation(scene, params, particles)
    sim.probes.sample(sim)
    p = sim.probes.probes[0]
    u = p.samples[0][:, 0]
    np.testing.assert_allclose(u, G * p.points[:, 1], atol=0.01 * G * 0.8)
    assert np.all(np.abs(p.samples[0][:, 1]) < 1e-12)


def test_probe_air_concentration_is_zero_in_water_next_to_a_wall(ti64, tmp_path, monkeypatch, capsys):
    """Water at rest on a floor, air as a phase but none seeded: points whose kernel support
    reaches into the floor's wall layers read C = 0 (the density is divided by the non-wall
    part of the support), and a point above the water reads as air (density 0)."""
    scene = scene_from_dict({
        "dim": 2, "domain": {"min": [0, 0], "max": [1, 0.6], "periodic": [{"axis": "x"}]},
        "gravity": [0, -9.81],
        "phases": [{"name": "water", "rho0": 1000.0, "mu": 1e-3}, {"name": "air", "rho0": 1.0, "mu": 1.8e-5}],
        "solids": [{"type": "box", "name": "floor", "min": [0, -0.1], "size": [1, 0.1]}],
        "fluids": [{"phase": "water", "min": [0, 0], "size": [1, 0.3]}],
        "probes": [{"name": "line", "line": [[0.5, 0.005], [0.5, 0.1]], "n": [20]},
                   {"name": "dry", "points": [[0.5, 0.5]]}],
        "numerics": {"dx": 0.02, "t_end": 1.0, "precision": "f64"},
    })
    sim = Simulation(scene)
    sim.probes.sample(sim)
    line, dry = sim.probes.probes
    m = line.means()
    assert m["sigma_wall"][0] > 0.3  # the first point is 0.25 dx above the floor
    assert m["sigma_wall"][-1] == 0.0
    # partition of unity at h/dx = 1.3 to 0.5 %, the wall lattice's share likewise
    np.testing.assert_allclose(m["C"], 0.0, atol=0.01)
    # empty space has density 0: C = rho_w / (rho_w - rho_a), a shade above 1
    assert dry.means()["C"][0] == pytest.approx(1000.0 / 999.0, rel=1e-12)
    sim.probes.sample(sim)
    sim.probes.write(tmp_path)  # plots: the line's profile and both probes' time series, a point probe no profile
    for name in ("line_profile.png", "line_series.png", "dry_series.png"):
        assert (tmp_path / "probes" / name).read_bytes()[:4] == b"\x89PNG", name
    assert not (tmp_path / "probes" / "dry_profile.png").exists()
    line.samples, line.times = [], []  # a probe without samples (a window after the end): its CSV files only
    sim.probes.write(tmp_path / "none")
    assert (tmp_path / "none" / "probes" / "line.csv").is_file()
    assert not (tmp_path / "none" / "probes" / "line_series.png").exists()

    def fails(p, path):
        raise MemoryError("no room for the picture")

    monkeypatch.setattr(sim.probes, "_plot_profile", fails)
    sim.probes.write(tmp_path / "fails")  # a picture that fails is a warning: the run's results are the CSV files
    assert "line_profile.png not drawn (MemoryError: no room for the picture)" in capsys.readouterr().err
    assert (tmp_path / "fails" / "probes" / "line_mean.csv").is_file()
    for sums in (line.sum, line.sum2, line.sum_fluid, line.count_fluid):  # and nothing averaged: its means are
        sums[...] = 0.0                                                    # NaN, not zeros (or a C above 1)
    line.count = 0
    sim.probes.write(tmp_path / "empty")
    with open(tmp_path / "empty" / "probes" / "line_mean.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 20 and all(r["samples"] == "0" for r in rows)
    for col in ("mean_u_x", "mean_rho", "sigma_wall", "air_concentration", "fluid_u_x"):
        assert all(math.isnan(float(r[col])) for r in rows), col


def test_probe_gives_the_fluid_own_velocity_where_walls_and_empty_space_fill_the_support(ti64, tmp_path):
    """Water 0.3 m deep on a floor, every particle moving at U0 along x: Eq. 14's velocity is U0 sigma, short of
    U0 where the floor's layers or the empty space above fill part of the support, while the fluid's own
    velocity (u / sigma, fluid_u_x in the mean file) is U0 at every point with water in its support."""
    U0 = 0.7
    scene = scene_from_dict({
        "dim": 2, "domain": {"min": [0, 0], "max": [1, 0.6], "periodic": [{"axis": "x"}]},
        "gravity": [0, 0], "phases": [{"name": "water", "rho0": 1000.0, "mu": 1e-3}],
        "solids": [{"type": "box", "name": "floor", "min": [0, -0.1], "size": [1, 0.1]}],
        "fluids": [{"phase": "water", "min": [0, 0], "size": [1, 0.3], "pressure": "zero"}],
        "probes": [{"name": "line", "line": [[0.5, 0.005], [0.5, 0.35]], "n": [36]}],
        "numerics": {"dx": 0.02, "t_end": 1.0, "u_ref": 1.0, "precision": "f64"},
    })
    params = derive(scene)
    particles = build_particles(scene, params)
    particles.v[particles.kind == 0, 0] = U0
    sim = Simulation(scene, params, particles)
    sim.probes.sample(sim)
    p = sim.probes.probes[0]
    m = p.means()
    sigma = p.samples[0][:, 3]
    wet = sigma > 0.0
    assert wet[0] and not wet[-1]  # 0.25 dx above the floor, and 0.05 m above the water
    np.testing.assert_allclose(m["u"][wet, 0], U0 * sigma[wet], rtol=1e-12)
    assert m["u"][0, 0] < 0.75 * U0 and m["u"][wet, 0].min() < 0.1 * U0  # the floor's share, the surface's edge
    np.testing.assert_allclose(m["u_fluid"][wet, 0], U0, rtol=1e-12)
    assert np.all(np.isnan(m["u_fluid"][~wet]))
    sim.probes.write(tmp_path)
    rows = list(csv.DictReader(open(tmp_path / "probes" / "line_mean.csv")))
    assert float(rows[0]["fluid_u_x"]) == pytest.approx(U0, rel=1e-8)
    assert float(rows[0]["mean_u_x"]) < 0.75 * U0


def test_probe_leaves_out_particles_marked_for_removal(ti64):
    """A particle the step's kick marked REMOVED (non-finite, too fast, density out of its band) stays in the
    link cells until the next binning; the probes, which sample after the step, leave it out: one NaN
    particle must not poison a probe's means for the rest of its window."""
    from sph_taichi.physics.kernels import get_kernel

    scene, params, particles = probe_scene(1.0)
    sim = Simulation(scene, params, particles)
    st = sim.solver.state
    n = st.n_active
    x, kind, v = st.x.to_numpy(), st.kind.to_numpy(), st.v.to_numpy()
    points = sim.probes.probes[0].points
    near = np.linalg.norm(x[:n] - points[6], axis=1) < params.h  # around the middle point of the line
    assert near.sum() >= 3
    kind[:n][near] = REMOVED
    v[:n][near] = np.nan
    st.kind.from_numpy(kind)
    st.v.from_numpy(v)
    sim.probes.sample(sim)
    got = sim.probes.probes[0].samples[0]
    assert np.isfinite(got).all()
    # Eq. 14 over the particles that stay, summed here over all pairs (the box is periodic; the line is
    # 0.2 from its edges, farther than 2h, so no image is needed)
    keep = kind[:n] != REMOVED
    d = np.linalg.norm(points[:, None, :] - x[:n][keep][None, :, :], axis=-1)
    w = params.kernel_alpha * get_kernel(params.kernel).f_np(d / params.h)
    m = params.phases[0].mass
    rho = st.rho.to_numpy()[:n][keep]
    np.testing.assert_allclose(got[:, 2], (m * w).sum(1), rtol=1e-12)
    np.testing.assert_allclose(got[:, 0], (m / rho * w * v[:n][keep][:, 0]).sum(1), rtol=1e-12, atol=1e-14)
    assert got[6, 2] < 0.9 * got[0, 2]  # the middle point lost the removed particles' mass

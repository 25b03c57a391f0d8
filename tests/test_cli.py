"""The command line as a user meets it: every shipped config runs, bad input exits 2 with the
key named, an unstable run exits 3 and keeps its last good frame."""
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from sph_taichi.output.logs import read_csv
from sph_taichi.output.vtk import read_frame, read_pvd

from conftest import CONFIGS, ROOT, run_cli

SHIPPED = sorted(p.name for p in CONFIGS.glob("*.yaml"))
assert len(SHIPPED) >= 14, SHIPPED  # a glob that found nothing would leave the configs' test with no case
PNG = b"\x89PNG\r\n\x1a\n"
CONTRACT_ARRAYS = {"velocity", "pressure", "density", "mass", "phase", "kind", "id"}


@pytest.mark.parametrize("name", SHIPPED)
def test_every_shipped_config_runs_a_few_steps(tmp_path, name):
    out = tmp_path / "run"
    code, stdout, stderr = run_cli(CONFIGS / name, "--out", out, "--quiet", "--set", "numerics.max_steps=3")
    assert code == 0, stderr
    assert "Traceback" not in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["steps"] == 3 and summary["exit_code"] == 0
    assert summary["stopped_by"] == "max_steps" and "numerics.max_steps = 3 reached at t =" in summary["message"]
    assert "numerics.max_steps = 3 reached" in stderr  # said even with --quiet: the run is short of t_end
    assert summary["light_passes"] in ("serial", "parallel")
    assert summary["pair_walk"] in ("once", "gather")
    config = yaml.safe_load((out / "config.yaml").read_text())
    assert config["numerics"]["max_steps"] == 3 and "h_over_dx" in config["numerics"]  # resolved
    params = json.loads((out / "params.json").read_text())
    for key in ("dx", "h", "c0", "phases", "counts", "dt_governing", "taichi", "backend"):
        assert key in params
    for ph in params["phases"]:
        assert math.isclose(ph["B"], ph["rho0"] * params["c0"] ** 2 / ph["gamma"], rel_tol=1e-12)
    diag = read_csv(out / "diagnostics.csv")
    for col in ("step", "t", "dt", "n_active", "kinetic_energy", "max_speed", "wall_s"):
        assert col in diag
    assert any(c.startswith("mass_") for c in diag)
    frames = read_pvd(out / "series.pvd")
    assert len(frames) >= 2 and frames[0][0] == 0.0
    frame = read_frame(frames[-1][1])
    assert CONTRACT_ARRAYS <= set(frame)
    assert frame["points"].shape[1] == 3 and frame["velocity"].shape[1] == 3
    assert len(frame["id"]) == params["counts"]["total"]
    assert (out / "diagnostics.png").read_bytes()[:8] == PNG


def test_check_prints_derived_numbers_and_writes_nothing(tmp_path):
    out = tmp_path / "never"
    code, stdout, stderr = run_cli(CONFIGS / "dam_break.yaml", "--check", "--out", out)
    assert code == 0, stderr
    assert "c0 =" in stdout and "particles:" in stdout and "acoustic governs" in stdout
    from sph_taichi.config.loader import load_scene
    from sph_taichi.params import derive

    params = derive(load_scene(CONFIGS / "dam_break.yaml"))  # the least number of steps: t_end over the start's dt
    assert f"steps to t_end: about {params.t_end / params.dt_initial:,.0f} at the start's step (" in stdout, stdout
    cfg = yaml.safe_load((CONFIGS / "dam_break.yaml").read_text())  # the sound speed and step by hand
    num, water = cfg["numerics"], cfg["phases"][0]
    assert not {"c0", "c0_factor", "cfl_force", "cfl_viscous"} & set(num)  # the schema's defaults: 10, 0.25, 0.125
    g, H = abs(cfg["gravity"][1]), cfg["fluids"][0]["size"][1]  # the column at rest, its height along gravity
    h = num["h_over_dx"] * num["dx"]
    c0 = 10.0 * math.sqrt(2.0 * g * H)
    dt = min(num["cfl"] * h / c0, 0.25 * math.sqrt(h / g), 0.125 * h * h / (water["mu"] / water["rho0"]))
    assert math.isclose(params.c0, c0, rel_tol=1e-12) and math.isclose(params.dt_initial, dt, rel_tol=1e-12)
    assert f"c0 = {c0:.4g} m/s" in stdout and f"-> {dt:.3g} s (acoustic governs)" in stdout, stdout
    code, stdout, stderr = run_cli(CONFIGS / "dam_break.yaml", "--check", "--set", "numerics.c0=30",
                                   "--set", "numerics.max_steps=7")
    assert code == 0 and "steps to t_end: about " in stdout and "u_ref" not in stdout, stderr  # no u_ref
    assert "; numerics.max_steps stops the run at 7\n" in stdout, stdout
    code, stdout, stderr = run_cli(CONFIGS / "dam_break.yaml", "--check", "--set", "gravity=[0,-1e30]")  # a typo
    huge = derive(load_scene(CONFIGS / "dam_break.yaml", ["gravity=[0,-1e30]"]))
    assert huge.t_end / huge.dt_initial > 1e18  # read at a glance, not as twenty digits
    assert code == 0 and f"steps to t_end: about {huge.t_end / huge.dt_initial:.2g} at the start's step (" in stdout
    assert not out.exists()


def test_check_names_the_sliding_wall_and_params_keep_it(tmp_path):
    code, stdout, stderr = run_cli(CONFIGS / "couette.yaml", "--check")
    assert code == 0, stderr
    assert "sliding wall sliding plate: velocity (2.5e-05, 0) m/s" in stdout, stdout
    out = tmp_path / "run"
    code, _, stderr = run_cli(CONFIGS / "couette.yaml", "--out", out, "--quiet", "--set", "numerics.max_steps=2")
    assert code == 0, stderr
    params = json.loads((out / "params.json").read_text())
    assert params["sliding_walls"] == [["sliding plate", [2.5e-05, 0.0]]]
    frame = read_frame(read_pvd(out / "series.pvd")[-1][1])
    wall = frame["kind"] == 1
    top = frame["points"][:, 1] > 1e-3
    assert (wall & top).any() and (wall & ~top).any()
    assert np.allclose(frame["velocity"][wall & top, 0], 2.5e-5) and not frame["velocity"][wall & ~top].any()


def test_set_reaches_list_items(tmp_path):
    out = tmp_path / "run"
    code, _, stderr = run_cli(CONFIGS / "dam_break.yaml", "--out", out, "--quiet", "--set", "numerics.max_steps=1",
                              "--set", "fluids.0.size=[0.1,0.2]", "--set", "fluids.0.min.1=0.01",
                              "--set", "numerics.dx=0.01")
    assert code == 0, stderr
    config = yaml.safe_load((out / "config.yaml").read_text())
    assert config["fluids"][0]["size"] == [0.1, 0.2] and config["fluids"][0]["min"] == [0.0, 0.01]
    counts = json.loads((out / "params.json").read_text())["counts"]
    assert counts["fluid"] == 10 * 20


BAD = [
    (["--set", "numerics.foo=1"], "numerics.foo", "unknown key (got 1)\n"),  # nothing near it: no guess
    (["--set", "numerics.cfll=0.2"], "numerics.cfll", "unknown key (got 0.2); did you mean cfl?"),
    (["--set", "solids.0.sizee=[1,1]"], "solids.0.sizee", "unknown key (got [1, 1]); did you mean size?"),
    (["--set", "numerics.guard.density_bnd=[0.5,2]"], "numerics.guard.density_bnd", "did you mean density_band?"),
    (["--set", "numerics.dx=abc"], "numerics.dx", "number (got 'abc')"),
    (["--set", "numerics.cfl=5"], "numerics.cfl", "less than or equal to 1 (got 5)"),
    (["--set", "numerics.precision=f16"], "numerics.precision", "'f32' or 'f64' (got 'f16')"),
    (["--set", "fluids.0.min=[0.5,0.5]"], "fluids.0", "the block [0.5, 0.5, 0.646, 0.792] is not inside the domain"),
    (["--set", "fluids.0.phase=oil"], "fluids.0.phase", "(got 'oil')"),
    (["--set", "gravity=[0,0,-9.81]"], "gravity", "needs 2 entries for dim = 2 (got [0.0, 0.0, -9.81])"),
    (["--set", "solids=[]"], "fluids.0", "fall out of the domain"),
    (["--set", "numerics.dx=0.2"], "fluids.0.size", "smaller than numerics.dx = 0.2"),
    (["--set", "fluids.3.min=[0,0]"], "fluids.3", "index 3 is out of range"),
    (["--set", "numerics.dx"], "numerics.dx", "key=value"),
    (["--set", "solids.0.type=sphere"], "solids.0", "Input tag 'sphere'"),
    (["--set", "numerics.guard.density_band=[1.1,2]"], "numerics.guard.density_band",
     "low < 1 < high (got [1.1, 2.0])"),
    (["--arch", "tpu"], "--arch", "tpu"),
    (["--set", "numerics.sgs.mixing_length=0.003"], "numerics.sgs.mixing_length",
     "numerics.sgs.enabled: true or leave mixing_length out (got 0.003)"),
    (["--set", "numerics.sgs.enabled=true", "--set", "numerics.sgs.mixing_length=-1"], "numerics.sgs.mixing_length",
     "greater than 0 (got -1)"),
    (["--set", "runtime.pair_walk=once", "--set", "domain.periodic=[{axis: x}, {axis: y}]"], "runtime.pair_walk",
     "an axis that is not periodic; use 'gather' or 'auto' (got 'once')"),
    (["--set", "numerics.integrator=verlet", "--set", "numerics.sgs.enabled=true"], "numerics.integrator",
     "numerics.sgs.enabled is not supported with it; use 'midpoint' (got 'verlet')"),
    (["--set", "numerics.integrator=verlet", "--set", "runtime.pair_walk=gather"], "numerics.integrator",
     "it needs the pair-once walk"),
    (["--set", "numerics.integrator=verlet", "--set", "numerics.density_diffusion=0.1"], "numerics.integrator",
     "numerics.density_diffusion is not supported"),
    (["--set", "numerics.integrator=verlet", "--set", "numerics.shifting=1"], "numerics.integrator",
     "numerics.shifting is not supported with it; use 'midpoint' (got 'verlet')"),
    (["--set", "numerics.integrator=verlet", "--set", "numerics.wall_separation=isolated"], "numerics.integrator",
     "numerics.wall_separation is not supported with it; use 'midpoint' (got 'verlet')"),
    (["--set", "numerics.wall_tension=true"], "numerics.wall_tension",
     "true needs numerics.wall_clearance above 0 (got 0)"),
    (["--set", "solids.0.velocity=[1,0]"], "solids.0.velocity",
     "must be open on both sides of x (its walls ['x-', 'x+'] would move through the fluid; got velocity [1.0, 0.0])"),
    (["--set", "probes=[{name: a/b, points: [[0.1, 0.1]]}]"], "probes.0.name", "(got 'a/b')"),
    (["--set", "numerics.capacity=100"], "numerics.capacity", "100 is below the 14,198 particles"),
    (["--set", "probes=[{name: p, line: [[5, 5], [6, 6]]}]"], "probes.0.line",
     "wholly outside the domain [0, 0] to [0.584, 0.584] (got [[5.0, 5.0], [6.0, 6.0]])"),
    (["--set", "numerics.dx=1e-6"], "numerics.dx",
     "1e-06 m fills the fluid blocks with about 42,632,000,000 particles"),
    (["--set", "probes=[{name: p, line: [[0.1, 0.1], [0.2, 0.2]], n: [5, 7]}]"], "probes.0.n",
     "a line takes one count, its number of points (got [5, 7])"),
    (["--set", "probes=[{name: p, grid: [[0.1, 0.1], [0.2, 0.2]], n: [5, 7, 3]}]"], "probes.0.n",
     "a grid takes one count for every axis or one per axis, 2 here (got [5, 7, 3])"),
    (["--set", "probes=[{name: p, points: [[0.1, 0.1], [-1, 0]]}]"], "probes.0.points.1",
     "outside the domain [0, 0] to [0.584, 0.584] (got [-1.0, 0.0])"),
    (["--set", "numerics.dx=.inf"], "numerics.dx", "Input should be a finite number (got inf)"),
    (["--set", "gravity=[0,.nan]"], "gravity.1", "Input should be a finite number (got nan)"),
    (["--set", "domain.max=[.inf,0.584]"], "domain.max.0", "Input should be a finite number (got inf)"),
    (["--set", "phases.0.mu=.inf"], "phases.0.mu", "Input should be a finite number (got inf)"),
    (["--out", ""], "--out", "an empty folder name (got ''); leave --out out for the default"),
    (["--set", "gravity=[0,-1e308]"], "numerics.c0", "is not a finite number (got inf); check gravity"),
    (["--set", "fluids.0.size=[146,292]", "--set", "numerics.dx=1e-6"], "fluids.0",  # not blamed on dx
     "the block [0, 0, 146, 292] is not inside the domain"),
    (["--set", "domain.periodic=[{axis: y}]"], "solids.0",  # the tank's floor and lid across the seam
     "the tank has walls across the periodic axis y (domain.periodic.0; on y-, y+)"),
]

BAD_GEOMETRY = [  # scenes that would run, but not as written (--check finds them)
    ("stepped_channel_d080.yaml", "solids.0.step_length=0.2", "domain",
     "the period along x (0.35 m) is not a whole number of solids.0's steps (l = 0.2 m; 1.75 steps)"),
    ("stepped_channel_d080.yaml", "domain.periodic.0.shift=[0.0,-0.1]", "domain.periodic.0.shift",
     "re-enters 2 steps higher, shift [0, 0.1] (got [0.0, -0.1])"),
    ("stepped_channel_d080.yaml", ("domain.max=[0.525,0.2]", "boundaries.outflow.min=[0.525,-0.15]"),
     "domain.periodic.0.shift",
     "re-enters 3 steps higher, shift [0, 0.15] (got [0.0, 0.1])"),
    ("stepped_channel_d080.yaml", "solids.0.count=1", "solids.0.count",
     "the period x = 0 to 0.35 m spans steps 1 to 2, but the chute has 1 (got 1)"),
    ("stepped_channel_d080.yaml", "solids.0.origin=[0.05,0.0]", "domain.min", "the period must start at a riser"),
    ("stepped_channel_d080.yaml", "boundaries.inflow.size=[0.001,0.1]", "boundaries.inflow.size",
     "an edge is smaller than numerics.dx = 0.005 (got [0.001, 0.1])"),
    ("poiseuille.yaml", "solids.0.open=[x-]", "solids.0",
     "walls across the periodic axis x (domain.periodic.0; on x+)"),
    ("dam_break_obstacle.yaml", "solids.1={type: polygon, vertices: [[0.4,0.0],[0.55,0.08],[0.55,0.0],[0.5,0.1]]}",
     "solids.1.vertices", "the polygon's edges 0 and 2 cross"),  # a bow tie
    ("dam_break_obstacle_two_phase.yaml", "air.phase=water", "air.phase",
     "'water' is the densest phase (rho0 = 1000 kg/m^3)"),
    ("stepped_channel_d080.yaml", "boundaries.inflow.min=[-0.45,-0.05]", "boundaries.inflow.min",
     "the region reaches into a solid at x = -0.4475 m just above its floor y = -0.05 m"),  # sunk into the flat
    ("channel_inflow_outflow.yaml", "boundaries.inflow.min=[-0.1,0.02]", "boundaries.inflow.min",
     "the region's floor y = 0.02 m is not on a solid at x = -0.09875 m"),  # above the bed
    ("stepped_channel_d080.yaml", "air.boxes.0.min=[0.0,-0.5]", "air.boxes.0",
     "the block [0, -0.5, 0.175, -0.45] is not inside the domain"),
    ("poiseuille.yaml", "solids.0.open=[x-, x+, x+]", "solids.0.open", "a side is listed twice"),
    ("stepped_channel_d080.yaml", ("numerics.dx=0.025", "numerics.h_over_dx=2.5"), "domain.periodic",
     "in the periodic stage from t = 1.5 s (boundaries.stages.1), periodic axis 0: length 0.35 m holds 2 link "
     "cells"),  # a traceback at the switch before
    ("channel_inflow_outflow.yaml", ("runtime.pair_walk=once", "domain.periodic=[{axis: x}, {axis: y}]",
                                     "boundaries.stages=[{t: 0, mode: open}, {t: 0.5, mode: periodic}]"),
     "runtime.pair_walk", "cannot run this scene: it needs an axis that is not periodic; use 'gather' or 'auto' "
     "(got 'once'); in the periodic stage from t = 0.5 s (boundaries.stages.1)"),
    ("dam_break.yaml", "solids.0.size=[1.0,1.0]", "solids.0.size",  # the surge left the domain: exit 3
     "the tank's x+ wall at x = 1 m lies outside the domain (x from 0 to 0.584 m)"),
    ("dam_break.yaml", "solids.0.min=[-0.1,0.0]", "solids.0.min", "the tank's x- wall at x = -0.1 m lies outside"),
    ("channel_inflow_outflow.yaml", "boundaries.inflow.min=[-0.05,0.0]", "boundaries.inflow.min",
     "the region reaches into the main region (its +x face at x = 0.05 m, past domain.min x = 0 m)"),
    ("channel_inflow_outflow.yaml", "boundaries.outflow.min=[0.3,0.0]", "boundaries.outflow.min",
     "the region lies inside the main region (x = 0.3 to 0.4 m, short of domain.max x = 0.6 m)"),
    ("dam_break_obstacle.yaml", "solids.1={type: polygon, vertices: [[0.3,0],[0.35,0],[0.35,0.05],[0.45,0.05],"
     "[0.35,0.05],[0.35,0.1],[0.3,0.1]]}", "solids.1.vertices", "the polygon's edges"),  # a spike of no width
    ("dam_break_obstacle.yaml", "probes=[{name: p, points: [[0.1, 0.1], [0.3, 0.01]]}]", "probes.0.points.1",
     "inside solids.1, where no fluid comes (got [0.3, 0.01])"),  # in the obstacle
]


GOOD_GEOMETRY = [  # outlines with vertices that make no corner, phases of one density, regions and tanks that reach
    # the domain's bounds: --check accepts them
    ("dam_break_obstacle.yaml", "solids.1={type: polygon, vertices: [[0.4,0.0],[0.55,0.0],[0.55,0.08],[0.4,0.0]]}"),
    ("dam_break_obstacle.yaml", "solids.1={type: steps, origin: [0.4, 0.2], step_height: 0.04, step_length: 0.05, "
                                "count: 2, upstream: 0, downstream: 0}"),  # a riser first and last: folds
    ("dam_break_obstacle_two_phase.yaml", "phases.1.rho0=1000.0"),  # the stress map's ratio 1
    ("channel_inflow_outflow.yaml", "domain.max=[0.7,0.15]"),  # a domain that holds its outflow region
    ("hydrostatic.yaml", "solids.0={type: tank, min: [0, 0], size: [2.0, 1.2]}"),  # a lid above the domain
]


@pytest.mark.parametrize("config,setting", GOOD_GEOMETRY, ids=[g[1] for g in GOOD_GEOMETRY])
def test_geometry_with_degenerate_corners_or_equal_densities_is_accepted(config, setting):
    code, stdout, stderr = run_cli(CONFIGS / config, "--check", "--set", setting)
    assert code == 0, (stdout, stderr)


@pytest.mark.parametrize("config,setting,key,text", BAD_GEOMETRY, ids=[str(b[1]) for b in BAD_GEOMETRY])
def test_geometry_that_contradicts_itself_exits_2_naming_the_key(config, setting, key, text):
    sets = [a for one in ((setting,) if isinstance(setting, str) else setting) for a in ("--set", one)]
    code, stdout, stderr = run_cli(CONFIGS / config, "--check", *sets)
    assert code == 2 and "Traceback" not in stderr, (stdout, stderr)
    assert f"{key}: " in stderr and text in stderr, stderr


BAD_EXPRESSIONS = [  # checked as the scene is read (--check too), before any particle is built
    ("dam_break.yaml", "fluids.0.where=__import__('os').getcwd() > 0", "fluids.0.where",
     "only the listed functions may be called"),
    ("dam_break.yaml", "fluids.0.where=y >", "fluids.0.where", "not a valid expression: invalid syntax (got 'y >')"),
    ("dam_break.yaml", "fluids.0.where=x + 1", "fluids.0.where",
     "must be a condition (a comparison), not a number (got 'x + 1')"),
    ("dam_break.yaml", "fluids.0.where=z < 0.1", "fluids.0.where", "z is not a coordinate of a 2-D scene"),
    ("channel_inflow_outflow.yaml", "boundaries.inflow.profile=U*(1 - 2*y/d)", "boundaries.inflow.profile",
     "u = 0 m/s at y = 0.025 m: the inflow must move into the domain (u > 0)"),
    ("channel_inflow_outflow.yaml", "boundaries.inflow.profile=U*x", "boundaries.inflow.profile", "unknown name 'x'"),
]


@pytest.mark.parametrize("config,setting,key,text", BAD_EXPRESSIONS, ids=[b[1] for b in BAD_EXPRESSIONS])
def test_bad_expressions_exit_2_naming_the_key(tmp_path, config, setting, key, text):
    code, stdout, stderr = run_cli(CONFIGS / config, "--check", "--set", setting)
    assert code == 2 and "Traceback" not in stderr, (stdout, stderr)
    assert f"{key}: " in stderr and text in stderr, stderr


@pytest.mark.parametrize("args,key,text", BAD, ids=[b[1] + ":" + b[2] for b in BAD])
def test_bad_input_exits_2_naming_the_key(tmp_path, args, key, text):
    out = tmp_path / "run"
    code, stdout, stderr = run_cli(CONFIGS / "dam_break.yaml", "--out", out, "--quiet", *args)
    assert code == 2, (stdout, stderr)
    assert "Traceback" not in stderr
    assert key in stderr and text in stderr, stderr
    assert not out.exists()


BAD_SLIDING = [
    ("solids.1.velocity=[1,0,0]", "needs 2 entries"),
    ("solids.1.condition=free_slip", "exerts no tangential stress"),
    ("solids.1.size.0=1e-4", "must span the domain along x ([0, 0.00025] m)"),
    ("solids.1.velocity=[0,1e-5]", "must span the domain along y"),
    ("solids.1={type: polygon, vertices: [[0,0.001],[0.00025,0.001],[0.00025,0.00125]], velocity: [1.0e-5, 0]}",
     "only box and tank solids may slide"),
]


@pytest.mark.parametrize("setting,text", BAD_SLIDING, ids=[b[1] for b in BAD_SLIDING])
def test_a_sliding_wall_that_would_move_through_the_fluid_exits_2(tmp_path, setting, text):
    out = tmp_path / "run"
    code, _, stderr = run_cli(CONFIGS / "couette.yaml", "--out", out, "--quiet", "--set", setting)
    assert code == 2 and "Traceback" not in stderr
    assert "solids.1.velocity" in stderr and text in stderr, stderr
    assert not out.exists()


def test_the_unfiltered_centred_leapfrog_in_a_viscous_fluid_exits_2(tmp_path):
    out = tmp_path / "run"
    code, _, stderr = run_cli(CONFIGS / "couette.yaml", "--out", out, "--quiet", "--set", "numerics.integrator=verlet",
                              "--set", "numerics.verlet_filter=0")
    assert code == 2 and "Traceback" not in stderr
    assert "numerics.verlet_filter" in stderr and "grow at any step length" in stderr and "(got 0)" in stderr, stderr
    assert not out.exists()
    code, _, stderr = run_cli(CONFIGS / "couette.yaml", "--check", "--set", "numerics.integrator=verlet",
                              "--set", "numerics.verlet_filter=0", "--set", "numerics.verlet_steps=10")
    assert code == 2 and "Euler steps every numerics.verlet_steps only reset it" in stderr, stderr


def test_refill_max_fill_without_the_refill_exits_2(tmp_path):
    out = tmp_path / "run"
    code, _, stderr = run_cli(CONFIGS / "dam_break_obstacle_two_phase.yaml", "--out", out, "--quiet",
                              "--set", "air.refill_max_fill=0.5")
    assert code == 2 and "Traceback" not in stderr
    assert "air.refill_max_fill" in stderr and "set air.refill_every" in stderr and "0.5" in stderr, stderr
    assert not out.exists()


def test_refill_open_without_the_fill_threshold_exits_2(tmp_path):
    out = tmp_path / "run"
    code, _, stderr = run_cli(CONFIGS / "stepped_channel_d080.yaml", "--out", out, "--quiet",
                              "--set", "air.refill_max_fill=null", "--set", "air.refill_open=true")
    assert code == 2 and "Traceback" not in stderr
    assert "air.refill_open" in stderr and "set air.refill_max_fill" in stderr and "True" in stderr, stderr
    assert not out.exists()


def test_geometry_errors_of_the_obstacle_scene(tmp_path):
    code, _, stderr = run_cli(CONFIGS / "dam_break_obstacle.yaml", "--check", "--set", "numerics.dx=0.03")
    assert code == 2 and "solids.1.size" in stderr and "smaller than numerics.dx" in stderr


def test_unreadable_files_exit_2(tmp_path):
    code, _, stderr = run_cli(tmp_path / "missing.yaml")
    assert code == 2 and "no such file" in stderr
    bad = tmp_path / "bad.yaml"
    bad.write_text("numerics: [1, 2\n")
    code, _, stderr = run_cli(bad)
    assert code == 2 and "not valid YAML" in stderr and "line" in stderr
    bad.write_text("- a\n- b\n")
    code, _, stderr = run_cli(bad)
    assert code == 2 and "mapping" in stderr
    bad.write_bytes("name: chute\n# slope 15.9\u00b0\n".encode("cp1252"))  # not saved as UTF-8
    code, _, stderr = run_cli(bad, "--check")
    assert code == 2 and "line 2: not UTF-8 text (byte 0xb0)" in stderr and "Traceback" not in stderr, stderr
    bad.write_text("numerics:\n  dx: 0.01\n  dx: 0.02\n")
    code, _, stderr = run_cli(bad, "--check")
    assert code == 2 and "line 3, column 3" in stderr and "the key 'dx' is given twice" in stderr, stderr
    code, _, stderr = run_cli(tmp_path, "--check")
    assert code == 2 and "is a folder, not a YAML scene file" in stderr, stderr


def test_check_counts_the_inflow_and_outflow_particles():
    code, stdout, stderr = run_cli(CONFIGS / "channel_inflow_outflow.yaml", "--check", "--set", "numerics.dx=0.01")
    assert code == 0, stderr
    line = next(t for t in stdout.splitlines() if t.startswith("  particles: "))
    total, parts = line.split(": ")[1].split(" (")
    named = dict(reversed(p.split(" ")) for p in parts.rstrip(")").split(", "))
    assert set(named) == {"fluid", "wall", "inflow", "outflow"} and int(named["inflow"]) > 0, line
    assert sum(map(int, named.values())) == int(total), line


def test_check_finds_what_would_stop_the_run_before_its_first_step(tmp_path):
    """A periodic axis too short for the link cells is found by --check (exit 2, the key and the numbers), not by
    a traceback when the run starts."""
    code, stdout, stderr = run_cli(CONFIGS / "poiseuille.yaml", "--check", "--set", "numerics.dx=0.0002")
    assert code == 2 and "Traceback" not in stderr, stderr
    assert "domain.periodic: periodic axis 0: length 0.00025 m holds 0 link cells" in stderr, stderr
    assert "numerics.dx 0.0002 m" in stderr


def test_a_run_refuses_a_folder_holding_files_it_did_not_write(tmp_path):
    """A run clears its folder: --out at a folder of the user's own files (the scene itself, measurements) is
    refused with exit 2 and nothing in it changes; an empty folder and an earlier run's folder are taken."""
    own = tmp_path / "project"
    (own / "probes").mkdir(parents=True)
    (own / "probes" / "gauge.csv").write_text("t,h\n0,0.1\n")
    scene = own / "config.yaml"
    scene.write_text((CONFIGS / "dam_break.yaml").read_text())
    before = {p: p.read_bytes() for p in own.rglob("*") if p.is_file()}
    run = ["--quiet", "--set", "numerics.dx=0.02", "--set", "numerics.max_steps=1", "--set", "render=null"]
    code, _, stderr = run_cli(scene, "--out", own, *run)
    assert code == 2 and "Traceback" not in stderr, stderr
    assert f"--out {own}: holds files that are not a run's (config.yaml, probes/)" in stderr, stderr
    assert {p: p.read_bytes() for p in own.rglob("*") if p.is_file()} == before
    empty = tmp_path / "empty"
    empty.mkdir()
    code, _, stderr = run_cli(scene, "--out", empty, *run)
    assert code == 0, stderr
    code, _, stderr = run_cli(scene, "--out", empty, *run)  # an earlier run's folder
    assert code == 0, stderr


def test_unstable_run_exits_3_and_keeps_the_last_good_frame(tmp_path):
    """A sound speed of 0.3 m/s for a 0.3 m column: the density leaves its band within a few
    hundredths of a second. The message names the time, the particle and its position."""
    out = tmp_path / "run"
    code, stdout, stderr = run_cli(CONFIGS / "dam_break.yaml", "--out", out, "--quiet", "--set", "numerics.c0=0.3",
                                   "--set", "numerics.dx=0.01", "--set", "output.interval=0.01")
    assert code == 3, (stdout, stderr)
    assert "Traceback" not in stderr
    assert "unstable at t =" in stderr and "particle id" in stderr and "x = (" in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "unstable" and summary["exit_code"] == 3
    info = summary["unstable"]
    assert info["t"] > 0 and len(info["x"]) == 2 and "reason" in info
    assert info["reason"].startswith("density ratio rho/rho0 = ") and not 0.5 <= info["rho"] / 1000.0 <= 2.0, info
    assert f"rho = {info['rho']:.6g} kg/m^3" in stderr, stderr
    bad = read_frame(out / "unstable.vtp")  # the state it stopped in holds the particle named, where it was named
    k = int(np.flatnonzero(bad["id"] == info["id"])[0])
    np.testing.assert_allclose(bad["points"][k, :2], info["x"], rtol=1e-6)
    assert math.isclose(bad["density"][k], info["rho"], rel_tol=1e-6)
    frames = read_pvd(out / "series.pvd")
    assert frames and all(Path(f).is_file() for _, f in frames)
    assert frames[-1][0] <= info["t"]
    assert f"the run stopped at t = {info['t']:.6g} s; frames up to t = {frames[-1][0]:.6g} s" in stderr, stderr
    assert (out / "unstable.vtp").is_file()
    assert (out / "diagnostics.png").read_bytes()[:8] == PNG  # drawn after an unstable end too


def test_a_non_finite_value_stops_the_run_naming_the_particle_and_the_time(ti32):
    """A NaN in one particle's velocity reaches its neighbours' sums within the step: the guard stops the run
    after that step as unstable, the reason "non-finite value", naming a particle within 2h of the seeded one."""
    from sph_taichi.config.loader import load_scene
    from sph_taichi.simulation import Simulation

    sim = Simulation(load_scene(CONFIGS / "dam_break.yaml", ["numerics.dx=0.01", "numerics.t_end=0.05"]))
    st = sim.solver.state
    n = st.n_active
    kind, x0, ids = st.kind.to_numpy()[:n], st.x.to_numpy()[:n], st.id.to_numpy()[:n]
    seeded = int(np.flatnonzero(kind == 0)[len(np.flatnonzero(kind == 0)) // 2])
    v = st.v.to_numpy()
    v[seeded, 0] = np.nan
    st.v.from_numpy(v)
    summary = sim.run(progress=False)
    assert summary["status"] == "unstable" and summary["steps"] == 1, summary
    info = summary["unstable"]
    assert info["reason"].startswith("non-finite value"), info
    assert info["step"] == 1 and math.isclose(info["t"], summary["t"])
    named = int(np.flatnonzero(ids == info["id"])[0])
    assert np.linalg.norm(x0[named] - x0[seeded]) < 2.0 * sim.params.h


def test_frames_hold_the_state_and_the_output_keys_shape_them(tmp_path):
    """The hydrostatic tank at t = 0 through the command line's defaults (no --out: runs/<stem> under the working
    folder) in f64 and uncompressed: each fluid particle's frame values are the scene's, worked out here from its
    numbers (p = rho0 g (H - y), the Tait pressure of its density, m = rho0 dx^2). output.fields picks the arrays;
    output.frames false writes no frames and still ends ok with its checkpoint."""
    cfg = yaml.safe_load((CONFIGS / "hydrostatic.yaml").read_text())
    code, _, stderr = run_cli(CONFIGS / "hydrostatic.yaml", "--quiet", "--precision", "f64", "--set",
                              "numerics.max_steps=1", "--set", "output.compress=false", cwd=tmp_path)
    assert code == 0, stderr
    out = tmp_path / "runs" / "hydrostatic"
    assert json.loads((out / "params.json").read_text())["precision"] == "f64"
    first = read_pvd(out / "series.pvd")[0]
    assert first[0] == 0.0 and b"vtkZLibDataCompressor" not in Path(first[1]).read_bytes()
    frame = read_frame(first[1])
    fluid = frame["kind"] == 0
    rho0, g = cfg["phases"][0]["rho0"], abs(cfg["gravity"][1])
    H, dx = cfg["fluids"][0]["size"][1], cfg["numerics"]["dx"]
    c0 = 10.0 * cfg["numerics"]["u_ref"]  # the schema's c0_factor
    p, rho, y = frame["pressure"][fluid], frame["density"][fluid], frame["points"][fluid, 1]
    assert fluid.sum() == round(cfg["fluids"][0]["size"][0] / dx) * round(H / dx)
    np.testing.assert_allclose(p, rho0 * g * (H - y), rtol=0, atol=1e-9 * rho0 * g * H)
    np.testing.assert_allclose(p, rho0 * c0**2 / 7 * ((rho / rho0) ** 7 - 1), rtol=0, atol=1e-9 * rho0 * g * H)
    np.testing.assert_allclose(frame["mass"][fluid], rho0 * dx**2, rtol=1e-12)
    assert np.all(frame["phase"][fluid] == 0) and np.all(frame["velocity"][fluid] == 0.0)

    tiny = ["--quiet", "--set", "numerics.dx=0.02", "--set", "numerics.max_steps=1", "--set", "render=null"]
    code, _, stderr = run_cli(CONFIGS / "dam_break.yaml", "--out", tmp_path / "some", *tiny,
                              "--set", "output.fields=[velocity, id]")
    assert code == 0, stderr
    assert set(read_frame(read_pvd(tmp_path / "some" / "series.pvd")[-1][1])) == {"points", "velocity", "id"}
    code, _, stderr = run_cli(CONFIGS / "dam_break.yaml", "--out", tmp_path / "none", *tiny,
                              "--set", "output.frames=false")
    assert code == 0, stderr
    assert json.loads((tmp_path / "none" / "summary.json").read_text())["status"] == "ok"
    assert (tmp_path / "none" / "checkpoint.npz").is_file()
    assert not (tmp_path / "none" / "frames").exists() and not (tmp_path / "none" / "series.pvd").exists()


def test_a_scene_without_fluid_and_a_capacity_the_inflow_outgrows_end_with_their_exit_codes(tmp_path):
    """Fluid wholly inside a solid: exit 2 before any folder is made. A channel closed at its end (no outflow)
    with room for three more particles than it starts with: the inflow outgrows it, the run stops with status
    "capacity", exit 1, naming the key to raise."""
    code, _, stderr = run_cli(CONFIGS / "dam_break.yaml", "--out", tmp_path / "dry", "--quiet",
                              "--set", "fluids.0.min=[0.1,0.1]", "--set", "fluids.0.size=[0.05,0.05]",
                              "--set", "solids.1={type: box, name: block, min: [0.05, 0.05], size: [0.2, 0.2]}")
    assert code == 2 and "fluids: no fluid particle survives" in stderr and "Traceback" not in stderr, stderr
    assert not (tmp_path / "dry").exists()
    closed = ["--set", "numerics.dx=0.01", "--set", "numerics.t_end=1", "--set", "boundaries.outflow=null",
              "--set", "fluids.0.size=[0.6,0.05]",
              "--set", "solids.1={type: box, min: [0.6, -0.02], size: [0.03, 0.17]}"]
    code, stdout, stderr = run_cli(CONFIGS / "channel_inflow_outflow.yaml", "--check", *closed)
    assert code == 0, stderr
    n = int(next(t for t in stdout.splitlines() if t.startswith("  particles: ")).split()[1])
    out = tmp_path / "full"
    code, _, stderr = run_cli(CONFIGS / "channel_inflow_outflow.yaml", "--out", out, "--quiet", *closed,
                              "--set", f"numerics.capacity={n + 3}")
    assert code == 1 and "Traceback" not in stderr, stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "capacity" and f"set numerics.capacity larger (now {n + 3})" in summary["message"]
    assert summary["message"] in stderr


def test_rerun_replaces_stale_results(tmp_path):
    out = tmp_path / "run"
    code, _, stderr = run_cli(CONFIGS / "dam_break.yaml", "--out", out, "--quiet", "--set", "numerics.max_steps=2",
                              "--set", "numerics.dx=0.01", "--set", "output.interval=1e-5")
    assert code == 0, stderr
    n_first = len(list((out / "frames").glob("*.vtp")))
    assert n_first == 3  # t = 0 and after each step: more than the second run writes
    code, _, stderr = run_cli(CONFIGS / "dam_break.yaml", "--out", out, "--quiet", "--set", "numerics.max_steps=1",
                              "--set", "numerics.dx=0.01")
    assert code == 0, stderr
    assert len(list((out / "frames").glob("*.vtp"))) == 2 < n_first + 1


def test_package_entry_point_is_the_cli():
    assert (ROOT / "sph_taichi" / "__main__.py").read_text().strip().endswith("raise SystemExit(main())")


def test_plot_draws_a_run_folder_and_refuses_what_it_cannot_draw(tmp_path):
    out = tmp_path / "run"
    code, _, stderr = run_cli(CONFIGS / "dam_break.yaml", "--out", out, "--quiet", "--set", "numerics.max_steps=4",
                              "--set", "numerics.dx=0.01", "--set", "output.interval=1e-4")
    assert code == 0, stderr
    first = (out / "diagnostics.png").read_bytes()
    assert first[:8] == PNG
    (out / "diagnostics.png").unlink()
    code, stdout, stderr = run_cli("plot", out)
    assert code == 0, stderr
    assert stdout.strip() == str(out / "diagnostics.png")
    assert (out / "diagnostics.png").read_bytes() == first  # the picture the run drew at its end
    code, stdout, stderr = run_cli("plot", out, "--output", tmp_path / "d.pdf")
    assert code == 0, stderr
    assert (tmp_path / "d.pdf").read_bytes()[:5] == b"%PDF-"
    code, stdout, stderr = run_cli("plot", out, "--output", "history.svg")  # a relative name: in the run folder
    assert code == 0 and stdout.strip() == str(out / "history.svg"), stderr
    assert b"<svg" in (out / "history.svg").read_bytes()[:1000]
    assert not list(out.glob("*.part*")) and not list(tmp_path.glob("*.part*"))
    for args, what in ((["plot", tmp_path / "nowhere"], "no such run folder"),
                       (["plot", out, "--output", tmp_path / "d.txt"], "must end in .png, .pdf or .svg"),
                       (["plot", out, "--output", tmp_path / "no" / "d.png"], "no folder"),
                       (["plot", tmp_path], "no diagnostics.csv")):
        code, _, stderr = run_cli(*args)
        assert code == 2 and what in stderr and "Traceback" not in stderr, (args, stderr)
    empty = tmp_path / "empty"
    empty.mkdir()
    head = (out / "diagnostics.csv").read_text().splitlines()[0]
    (empty / "diagnostics.csv").write_text(head + "\n3,0.1\n")  # a row cut short by a crash is not drawn
    code, _, stderr = run_cli("plot", empty)
    assert code == 2 and "no complete row with a time" in stderr, stderr
    assert not (empty / "diagnostics.png").exists()


@pytest.mark.parametrize("stop", [OSError("No space left on device"), KeyboardInterrupt()],
                         ids=["full disk", "Ctrl-C"])
def test_a_write_that_fails_keeps_the_old_file_and_leaves_no_part_file(tmp_path, monkeypatch, stop):
    """A frame, the series, a JSON document or the checkpoint that cannot be written whole leaves what was there
    before and no .part file beside it, and the error goes on to the caller."""
    import pyvista

    from sph_taichi import checkpoint
    from sph_taichi.output.logs import write_json
    from sph_taichi.output.vtk import write_pvd, write_vtp

    points = np.zeros((3, 3))
    frame, series, doc, ckpt = (tmp_path / n for n in ("f.vtp", "series.pvd", "summary.json", "checkpoint.npz"))
    write_vtp(frame, points, {"rho": np.ones(3)})
    write_pvd(series, [(0.0, "f.vtp")])
    write_json(doc, {"status": "completed"})
    checkpoint.write(ckpt, {"a": np.arange(3)})
    before = {f: f.read_bytes() for f in (frame, series, doc, ckpt)}

    def half_then_stop(target):  # a writer that gets part of its file out, then meets the disk's end or Ctrl-C
        if hasattr(target, "write"):
            target.write(b"half a file")
        else:
            Path(target).write_bytes(b"half a file")
        raise stop

    monkeypatch.setattr(pyvista.PolyData, "save", lambda self, name, **kw: half_then_stop(name))
    monkeypatch.setattr(checkpoint.np, "savez", lambda fh, **arrays: half_then_stop(fh))
    monkeypatch.setattr(Path, "write_text", lambda self, text: half_then_stop(self))
    for write in (lambda: write_vtp(frame, points, {"rho": np.zeros(3)}), lambda: write_pvd(series, []),
                  lambda: write_json(doc, {"status": "running"}), lambda: checkpoint.write(ckpt, {"a": np.ones(2)})):
        with pytest.raises(type(stop)):
            write()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f.name for f in before)
    assert all(f.read_bytes() == data for f, data in before.items())


def test_a_process_that_exits_during_a_write_leaves_no_part_file(tmp_path):
    """The frame writer is a daemon thread: a third Ctrl-C ends the process while it may be writing. The write's
    temporary file goes at exit, and the old file stays as it was."""
    import subprocess
    import sys

    (tmp_path / "f.vtp").write_text("the frame before")
    script = f"""
import threading, time
from pathlib import Path
from sph_taichi.output.logs import replacing

started = threading.Event()

def write():
    with replacing(Path({str(tmp_path / "f.vtp")!r}), Path({str(tmp_path / "f.vtp.part.vtp")!r})) as tmp:
        tmp.write_text("half a frame")
        started.set()
        time.sleep(60)  # still writing when the process ends

threading.Thread(target=write, daemon=True).start()
started.wait(10)
assert Path({str(tmp_path / "f.vtp.part.vtp")!r}).is_file()
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.vtp"]
    assert (tmp_path / "f.vtp").read_text() == "the frame before"


def test_diagnostics_plot_reads_complete_rows_and_mean_steps(tmp_path, capsys, monkeypatch):
    from sph_taichi.output import plot

    (tmp_path / "diagnostics.csv").write_text("step,t,dt,n_active\n0,0,0,5\n10,0.01,0.0004,5\n30,0.03,2e-5,6\n"
                                              "30,0.03,2e-5,6\n35,0.04")
    cols = plot._columns(tmp_path)
    assert cols["step"] == [0, 10, 30, 30] and cols["n_active"] == [5, 5, 6, 6]
    at, mean = plot.mean_time_steps(cols["t"], cols["step"])
    assert np.allclose(at, [0.01, 0.03]) and np.allclose(mean, [0.001, 0.001])  # not the rows' cut-short dt
    assert plot.plot_diagnostics(tmp_path).read_bytes()[:8] == PNG
    assert not list(tmp_path.glob("*.part*"))
    (tmp_path / "diagnostics.csv").write_text("step,t,stage,kinetic_energy\n0,0,closed,\n,0.1,closed,2.5\n")
    cols = plot._columns(tmp_path)  # a blank number is NaN (not text, which would make an axis of categories)
    assert cols["stage"] == ["closed", "closed"] and np.isnan(cols["kinetic_energy"][0])
    assert cols["kinetic_energy"][1] == 2.5 and np.isnan(cols["step"][1])
    assert plot.plot_diagnostics(tmp_path).read_bytes()[:8] == PNG  # a last row without a step number too
    (tmp_path / "diagnostics.csv").write_text("step,time\n0,0\n")
    assert plot._columns(tmp_path) == {} and plot.plot_diagnostics(tmp_path) is None  # no t column

    def fails(folder, path=None, note=None):
        raise OSError("No space left on device")

    monkeypatch.setattr(plot, "plot_diagnostics", fails)
    plot.plot_after_run(tmp_path)  # a warning, not the run's failure
    assert "diagnostics.png not drawn (OSError: No space left on device)" in capsys.readouterr().err


def test_progress_in_a_log_is_lines_not_a_redrawn_bar(tmp_path):
    """stderr that is not a terminal (a batch job's log, here a pipe) gets a progress line per tenth of the run
    and at least one a minute, and one at the end: no carriage returns."""
    code, _, stderr = run_cli(CONFIGS / "dam_break.yaml", "--out", tmp_path / "run", "--set", "numerics.dx=0.02",
                              "--set", "numerics.t_end=0.02", "--set", "output.interval=0.01")
    assert code == 0, stderr
    assert "\r" not in stderr, stderr
    said = [line for line in stderr.splitlines() if line.startswith("progress: ")]
    assert said and said[-1].startswith("progress: t = 0.02 of 0.02 s (100 %), "), stderr
    assert len(said) == len(set(said)) <= 11  # a tenth at a time at most, the end once


def test_line_progress_says_each_tenth_once_and_what_is_left():
    import io

    from sph_taichi.simulation import _LineProgress

    log = io.StringIO()
    bar = _LineProgress(10.0, 5.0, stream=log)  # a resumed run, from t = 5 s to 10 s
    for n, post in ((5.5, "step 10"), (6.2, "step 20"), (6.4, "step 25"), (9.0, "step 60"), (10.0, None)):
        bar.n = n
        if post:
            bar.set_postfix_str(post)
        bar.refresh()
    bar.close()
    lines = log.getvalue().splitlines()
    assert [line.split(",")[0] for line in lines] == ["progress: t = 6.2 of 10 s (62 %)",
                                                      "progress: t = 9 of 10 s (90 %)",
                                                      "progress: t = 10 of 10 s (100 %)"], lines
    assert "step 20" in lines[0] and "to go" in lines[0] and "step" not in lines[2] and "to go" not in lines[2]

    log = io.StringIO()
    bar = _LineProgress(10.0, 0.0, stream=log)  # stopped at 64 % (a Ctrl-C, max_steps): no time to go at the end
    bar.n = 6.4
    bar.refresh()
    bar.close()
    lines = log.getvalue().splitlines()
    assert len(lines) == 2 and "to go" in lines[0] and lines[1].startswith("progress: t = 6.4 of 10 s (64 %), ")
    assert "to go" not in lines[1], lines

    log = io.StringIO()
    bar = _LineProgress(10.0, 0.0, stream=log)
    bar.EVERY_S = 0.0  # a line at least every EVERY_S seconds, between the tenths too
    for n in (0.1, 0.2, 0.3):
        bar.n = n
        bar.refresh()
    assert [line.split(",")[0] for line in log.getvalue().splitlines()] == [
        f"progress: t = {n:g} of 10 s ({10 * n:.0f} %)" for n in (0.1, 0.2, 0.3)]


def test_a_closed_pipe_ends_the_command_without_a_traceback():
    """`python -m sph_taichi CONFIG --check | head -1`: the reader goes before the output is written; the command
    stops quietly (exit 1), as a shell tool does, and prints no traceback."""
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-m", "sph_taichi", str(CONFIGS / "dam_break.yaml"), "--check"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    proc.stdout.close()  # before the interpreter has started: every write meets a closed pipe
    err = proc.stderr.read()
    assert proc.wait(timeout=120) == 1 and "Traceback" not in err and "BrokenPipeError" not in err, err


def test_arch_gpu_runs_on_the_best_gpu_or_falls_back_to_the_cpu_with_a_warning(tmp_path):
    """--arch gpu takes CUDA, Vulkan or Metal where one works; without one it warns and runs on the CPU (Taichi's
    own ti.gpu probes OpenGL too, which crashes on some machines without a display)."""
    out = tmp_path / "run"
    code, _, stderr = run_cli(CONFIGS / "dam_break.yaml", "--arch", "gpu", "--out", out, "--quiet",
                              "--set", "numerics.dx=0.02", "--set", "numerics.max_steps=1", "--set", "render=null")
    assert code == 0, stderr
    params = json.loads((out / "params.json").read_text())
    assert params["requested_arch"] == "gpu"
    if params["backend"] in ("x64", "arm64"):
        assert "runtime.arch = 'gpu': no usable GPU backend found, running on the CPU" in stderr, stderr
    else:
        assert params["backend"] in ("cuda", "vulkan", "metal"), params["backend"]


def test_a_dx_that_does_not_divide_a_fluid_block_is_warned_of():
    """The dam break's column is 0.146 x 0.292 m: at dx = 0.02 m its lattice holds 7 x 14 points, 7 * 0.02 / 0.146
    of each edge, so the water is 8 % short of the column's mass; --check says so on stderr and still exits 0. At
    the shipped dx the lattice fills the column (no warning)."""
    code, _, stderr = run_cli(CONFIGS / "dam_break.yaml", "--check", "--set", "numerics.dx=0.02")
    filled = (7 * 0.02 / 0.146) * (14 * 0.02 / 0.292)
    assert code == 0 and f"warning: fluids.0: its lattice at numerics.dx = 0.02 m fills {100 * filled:.1f} %" in stderr
    assert f"{100 * (1 - filled):.1f} % less mass than the block" in stderr, stderr
    code, _, stderr = run_cli(CONFIGS / "dam_break.yaml", "--check")
    assert code == 0 and "warning" not in stderr, stderr


def test_check_warns_of_stills_after_t_end():
    code, _, stderr = run_cli(CONFIGS / "stepped_channel_d080.yaml", "--check", "--set", "numerics.t_end=1",
                              "--set", "render.stills=[0.5, 1.5, 10]")
    assert code == 0 and "warning: render.stills: 1.5, 10 s after numerics.t_end = 1 s will be left out" in stderr, \
        stderr


def test_check_warns_of_stages_after_t_end_and_of_blocks_that_place_nothing():
    code, _, stderr = run_cli(CONFIGS / "stepped_channel_d080.yaml", "--check", "--set", "numerics.t_end=1")
    assert code == 0 and ("warning: boundaries.stages.1: the periodic stage starts at t = 1.5 s, not before "
                          "numerics.t_end = 1 s: the run will not reach it") in stderr, stderr
    code, _, stderr = run_cli(CONFIGS / "stepped_channel_d080.yaml", "--check", "--set", "numerics.t_end=2")
    assert code == 0 and "boundaries.stages" not in stderr, stderr
    blocks = ("fluids=[{phase: water, min: [0, 0], size: [0.146, 0.292]}, {phase: water, min: [0.02, 0.02], "
              "size: [0.05, 0.05]}, {phase: water, min: [0.3, 0.0], size: [0.1, 0.1], where: 'y > 1'}]")
    code, stdout, stderr = run_cli(CONFIGS / "dam_break.yaml", "--check", "--set", blocks)
    assert code == 0, stderr
    for i, placed in ((0, True), (1, False), (2, False)):  # under the first block; outside its where
        assert (f"warning: fluids.{i}: no particle" in stderr) != placed, stderr


def test_diagnostics_rows_give_the_step_the_limits_set_and_the_summary_counts_the_cut_ones(ti32):
    """The step that lands on an output time is cut short: a row gives the step the limits set then (what the
    solver's next_dt gave for it) with the limit that set it, and dt_limit_counts counts the cut steps as
    "output", every step once. Before, a row gave the cut step under the limit's name."""
    from sph_taichi.config import load_scene
    from sph_taichi.simulation import Simulation

    sim = Simulation(load_scene(CONFIGS / "dam_break.yaml", ["numerics.dx=0.02", "numerics.t_end=0.05",
                                                               "output.interval=0.01"]))
    given, rows = [], []
    next_dt = sim.solver.next_dt

    def recorded():
        given.append(next_dt())
        return given[-1]

    sim.solver.next_dt = recorded
    summary = sim.run(progress=False, observers=(lambda s, snap: rows.append((s.diagnostics(snap, 0.0), s.dt)),))
    assert summary["status"] == "ok" and len(rows) == 6
    for row, taken in rows[1:]:
        assert (row["dt"], row["dt_limit"]) == given[row["step"] - 1] and taken < row["dt"], (row, taken)
    counts = summary["dt_limit_counts"]
    assert sum(counts.values()) == summary["steps"] == len(given) and counts["output"] == 5, counts


def test_the_end_of_a_staged_run_says_what_the_switch_kept_and_what_it_cost(tmp_path):
    """The stepped channel switching to its periodic stage at t = 0.04 s: the run's last lines say how many fluid
    particles the period kept and how many outside it went, and how long the new solver took to build, which
    summary.json's stage event holds and the loop's time includes."""
    out = tmp_path / "staged"
    code, stdout, stderr = run_cli(CONFIGS / "stepped_channel_d080.yaml", "--out", out, "--set", "numerics.dx=0.0125",
                                   "--set", "numerics.t_end=0.08", "--set", "boundaries.stages.1.t=0.04",
                                   "--set", "render=null", "--set", "probes=[]", "--set", "air.band_h=2")
    assert code == 0, stderr
    ev = json.loads((out / "summary.json").read_text())["stages"][0]
    assert ev["stage"] == "periodic" and 0 < ev["setup_s"] < json.loads((out / "summary.json").read_text())["loop_s"]
    line = (f"  stage periodic from t = 0.04 s: {ev['fluid_particles']:,} of {ev['fluid_before']:,} fluid particles "
            f"kept (those in the period), {ev['dropped_region_particles']:,} particles outside it dropped; its solver "
            f"built in {ev['setup_s']:.1f} s of the loop's time")
    assert line in stdout.splitlines(), stdout
    assert 0 < ev["fluid_particles"] < ev["fluid_before"] and ev["dropped_region_particles"] > 0, ev


def test_check_warns_of_an_output_interval_shorter_than_the_step():
    code, _, stderr = run_cli(CONFIGS / "dam_break.yaml", "--check", "--set", "output.interval=1e-6")
    assert code == 0 and ("warning: output.interval: 1e-06 s is shorter than the step at the start (") in stderr
    assert "every step will be cut to it, and the run writes about 1,000,000 frames to t_end = 1 s" in stderr, stderr
    code, _, stderr = run_cli(CONFIGS / "hydrostatic.yaml", "--check", "--set", "numerics.t_end=0.1")
    assert code == 0 and "warning" not in stderr, stderr  # longer than the run: a short trial, not warned of


def test_check_warns_of_a_solid_wholly_outside_the_domain():
    tank = "{type: tank, min: [0, 0], size: [0.584, 0.584]}"
    code, _, stderr = run_cli(CONFIGS / "dam_break.yaml", "--check", "--set",
                              f"solids=[{tank}, {{type: box, name: far, min: [2, 2], size: [0.1, 0.1]}}]")
    assert code == 0 and ("warning: solids.1: lies wholly outside the domain [0, 0] to [0.584, 0.584] m (its walls "
                          "span [2, 2] to [2.1, 2.1] m)") in stderr, stderr
    code, _, stderr = run_cli(CONFIGS / "dam_break.yaml", "--check", "--set",  # within the support: it may act
                              f"solids=[{tank}, {{type: box, name: near, min: [0.587, 0.1], size: [0.1, 0.1]}}]")
    assert code == 0 and "warning" not in stderr, stderr


def test_check_warns_of_probe_counts_beside_points():
    code, _, stderr = run_cli(CONFIGS / "dam_break.yaml", "--check", "--set",
                              "probes=[{name: p, points: [[0.1, 0.1], [0.2, 0.1]], n: [5]}]")
    assert code == 0 and ("warning: probes.0.n: [5] is not used beside points (it counts the points of a line or a "
                          "grid); the probe samples its 2 points") in stderr, stderr
    for probe in ("{name: p, points: [[0.1, 0.1], [0.2, 0.1]]}", "{name: p, line: [[0.1, 0.1], [0.2, 0.1]], n: [5]}"):
        code, _, stderr = run_cli(CONFIGS / "dam_break.yaml", "--check", "--set", f"probes=[{probe}]")
        assert code == 0 and "warning" not in stderr, stderr


def test_check_warns_of_probe_windows_after_t_end():
    code, _, stderr = run_cli(CONFIGS / "lid_driven_cavity.yaml", "--check", "--set", "numerics.t_end=15")
    assert code == 0, stderr
    for i in (0, 1):
        assert (f"warning: probes.{i}.average: the window 15 to 20 s opens after numerics.t_end = 15 s; its means "
                f"will have no sample (NaN)") in stderr, stderr
    code, _, stderr = run_cli(CONFIGS / "lid_driven_cavity.yaml", "--check", "--set", "numerics.t_end=15.5")
    assert code == 0 and "warning" not in stderr, stderr  # a window the run reaches, even in part

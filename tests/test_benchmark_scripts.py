"""The benchmark and stress scripts run end to end at their smallest size and write their
tables (CSV with the documented columns and finite numbers) into the folder given by --out."""
import csv
import math
import os
import subprocess
import sys

import pytest

from conftest import ROOT


def run_script(*args, timeout=240):
    proc = subprocess.run([sys.executable, *map(str, args)], capture_output=True, text=True, cwd=ROOT, check=False,
                          timeout=timeout)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    return proc.stdout


def read_rows(path):
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        return reader.fieldnames, list(reader)


def finite(row, names):
    for name in names:
        value = float(row[name])
        assert math.isfinite(value), f"{name} = {row[name]}"


def test_benchmark_quick_smallest_case_writes_into_out(tmp_path):
    sys.path.insert(0, str(ROOT / "scripts"))
    import benchmark

    docs_before = sorted(p.name for p in (ROOT / "docs").iterdir())
    run_script("scripts/benchmark.py", "--quick", "--cases", "hydrostatic", "--limit", "1", "--no-gpu",
               "--out", tmp_path)
    header, rows = read_rows(tmp_path / "benchmarks_quick.csv")
    assert header == benchmark.COLUMNS
    assert len(rows) == 1 and rows[0]["status"] == "ok" and rows[0]["default"] == "True"
    finite(rows[0], ["dx", "t_reached", "particles", "steps", "loop_s", "particle_steps_per_s", "peak_rss_mb",
                     "error", "error_alt"])
    assert float(rows[0]["error"]) < 0.1  # pressure within 10 % of rho0 g H even at dx = 0.1
    text = (tmp_path / "benchmarks.md").read_text()
    assert "<!-- quick:begin -->" in text and "python scripts/benchmark.py --quick" in text
    assert (tmp_path / "images" / "benchmark_quick_hydrostatic_pareto.png").is_file()
    assert (tmp_path / "images" / "benchmark_quick_hydrostatic_convergence.png").is_file()
    # a second case added with --merge keeps the first one's runs and command
    run_script("scripts/benchmark.py", "--quick", "--cases", "poiseuille", "--limit", "1", "--no-gpu",
               "--out", tmp_path, "--merge")
    _, rows = read_rows(tmp_path / "benchmarks_quick.csv")
    assert sorted(r["case"] for r in rows) == ["hydrostatic", "poiseuille"]
    assert [r["status"] for r in rows] == ["ok", "ok"]
    text = (tmp_path / "benchmarks.md").read_text()
    assert "### hydrostatic" in text and "### poiseuille" in text
    assert text.count("Produced by") == 2 and "--cases poiseuille" in text
    assert sorted(p.name for p in (ROOT / "docs").iterdir()) == docs_before


def test_stress_quick_smallest_run_writes_into_out(tmp_path):
    sys.path.insert(0, str(ROOT / "scripts"))
    import stress

    run_script("scripts/stress.py", "--quick", "--limit", "1", "--t-end", "0.2", "--dx", "0.04", "--out", tmp_path)
    header, rows = read_rows(tmp_path / "stress_quick.csv")
    assert header == stress.COLUMNS
    assert len(rows) == 1 and rows[0]["status"] == "ok"
    finite(rows[0], ["t_reached", "steps", "loop_s", "mass_drift", "energy_drift_ew", "amplitude_ratio",
                     "roughness_dx", "max_speed_c0", "peak_rss_mb"])
    assert float(rows[0]["mass_drift"]) == 0.0
    assert "<!-- stress_quick:begin -->" in (tmp_path / "stability.md").read_text()


@pytest.mark.parametrize("integrator, walk, tasks", [
    ("midpoint", "once", "the continuity walk in 2 and the momentum walk in 2 task(s): runtime.pair_walk once"),
    ("midpoint", "gather", "the continuity walk in 1 and the momentum walk in 1 task(s): runtime.pair_walk gather"),
    ("verlet", "once", "numerics.integrator verlet: one walk for the continuity and momentum sums in 2 task(s)"),
])
def test_profile_step_times_the_three_states_and_leaves_docs_alone(integrator, walk, tasks):
    """Each walk's time is the sum of its own tasks: the script counts them from the solver's walks
    and stops where the kernel has other parallel tasks (parallel light passes)."""
    before = (ROOT / "docs" / "benchmarks.md").read_text()
    out = run_script("scripts/profile_step.py", "--steps", "3", "--t-late", "0.001", "--no-doc",
                     "--set", f"runtime.pair_walk={walk}", "--set", f"numerics.integrator={integrator}")
    assert f"({tasks}" in out
    rows = [line for line in out.splitlines() if line.startswith("| ") and " s | " in line]
    assert [r.split(" | ")[0] for r in rows] == ["| on the lattice (first steps)", "| jittered by up to 0.25 dx",
                                                 "| developed (after t = 0.001 s)"]
    for r in rows:
        cells = r.strip("| ").split(" | ")
        ms, momentum, walls = (float(cells[i].split()[0]) for i in (2, 3, 5))
        if integrator == "verlet":
            assert cells[4] == "in the momentum walk"
            assert momentum > 0 and walls > 0 and momentum + walls < ms
        else:
            continuity = float(cells[4].split()[0])
            assert momentum > 0 and continuity > 0 and walls > 0 and momentum + continuity + walls < ms
    assert (ROOT / "docs" / "benchmarks.md").read_text() == before


def test_profile_step_refuses_a_kernel_whose_tasks_it_cannot_attribute():
    r = subprocess.run([sys.executable, "scripts/profile_step.py", "--steps", "1", "--t-late", "0.001", "--no-doc",
                        "--set", "runtime.light_passes=parallel"], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 2, r.stderr
    assert "--set runtime.light_passes=serial" in r.stderr and "Traceback" not in r.stderr


def test_light_passes_benchmark_times_both_modes_and_writes_into_out(tmp_path):
    import json

    run_script("scripts/benchmark_light_passes.py", "--sizes", "0.012", "--threads", "1", "--steps", "2",
               "--rounds", "1", "--out", tmp_path)
    data = json.loads((tmp_path / "benchmark_light_passes.json").read_text())
    (row,) = data["results"]
    assert row["threads"] == 1 and row["auto"] == "serial"
    assert all(math.isfinite(row["ms_median"][m]) and row["ms_median"][m] > 0 for m in ("serial", "parallel"))
    assert "<!-- light_passes:begin -->" in (tmp_path / "benchmarks.md").read_text()


def test_pair_walk_benchmark_times_both_walks_and_writes_into_out(tmp_path):
    import json

    run_script("scripts/benchmark_pair_walk.py", "--sizes", "0.012", "--threads", "1", "--steps", "2",
               "--rounds", "1", "--out", tmp_path)
    (row,) = json.loads((tmp_path / "benchmark_pair_walk.json").read_text())["results"]
    assert row["threads"] == 1 and row["particles"] > 0
    assert all(math.isfinite(row["ms_median"][m]) and row["ms_median"][m] > 0 for m in ("gather", "once"))
    assert "<!-- pair_walk:begin -->" in (tmp_path / "benchmarks.md").read_text()


def test_reach_benchmark_times_both_cell_sizes_each_pair_once_and_writes_into_out(tmp_path):
    import json

    run_script("scripts/benchmark_reach.py", "--sizes", "0.012", "--threads", "1", "--steps", "2",
               "--rounds", "1", "--out", tmp_path)
    (row,) = json.loads((tmp_path / "benchmark_reach.json").read_text())["results"]
    assert row["threads"] == 1 and row["particles"] > 0
    assert all(math.isfinite(row["ms_median"][m]) and row["ms_median"][m] > 0 for m in ("1", "2"))
    assert row["walks_once"] == {"1": [True, True], "2": [True, True]}  # both walks each pair once, both sizes
    assert row["cell_sizes"]["2"][1] < 0.6 * row["cell_sizes"]["1"][1]
    assert "<!-- reach:begin -->" in (tmp_path / "benchmarks.md").read_text()


def test_verlet_list_prototype_gives_the_cell_walks_sums(tmp_path):
    """benchmark_half_stencil.py --lists: the walks over Verlet lists and the compacted cell walks sum the
    same pairs as the cell walks (up to f32 rounding), and the lists hold the particles within 2h + skin."""
    import json

    run_script("scripts/benchmark_half_stencil.py", "--sizes", "30x20", "--threads", "1", "--repeats", "1",
               "--lists", "0.3", "--out", tmp_path)
    (row,) = json.loads((tmp_path / "benchmark_verlet_list.json").read_text())["results"]
    assert set(row["list_difference"]) == {"list_full", "list_full_nt", "list_half", "list_half_nt",
                                           "compact_full", "compact_half"}
    assert max(row["list_difference"].values()) < 1e-5 * row["max_sum"]
    # a jittered unit lattice: about pi (2.3 h)^2 = 28 particles within 2h + 0.3h, fewer at the edges
    e = row["entries_per_particle"]
    assert 20 < e["full"] < 29 and abs(e["half"] - e["full"] / 2) < 0.01
    assert "<!-- verlet_list:begin -->" in (tmp_path / "benchmarks.md").read_text()
    assert not (tmp_path / "benchmark_half_stencil.json").exists()


def test_vector_walks_give_the_gather_walks_sums_and_read_their_ir(tmp_path):
    """benchmark_half_stencil.py --vector: the branch-free gather walks sum the same pairs as the walk with
    the branch (up to f32 rounding: a lane past a row's end or beyond 2h must add nothing), and the IR of
    each was found, with the widths of its float vectors."""
    import json

    run_script("scripts/benchmark_half_stencil.py", "--sizes", "30x20", "--threads", "1", "--repeats", "1",
               "--vector", "--out", tmp_path)
    (row,) = json.loads((tmp_path / "benchmark_vector_walk.json").read_text())["results"]
    walks = {"vector_masked", "vector_padded", "vector_chunks", "vector_one_range"}
    assert set(row["vector_difference"]) == walks and set(row["vectorised"]) == walks
    assert max(row["vector_difference"].values()) < 1e-5 * row["max_sum"]
    # each kernel's IR was read, and LLVM's loop vectoriser took the candidates 4 or more at a time (the
    # x and y of one pair make 2-wide vectors whether or not the loop is vectorised)
    assert all(max(int(w) for w in row["vectorised"][k]) >= 4 for k in walks), row["vectorised"]
    assert "<!-- vector_walk:begin -->" in (tmp_path / "benchmarks.md").read_text()
    assert not (tmp_path / "benchmark_half_stencil.json").exists()


def test_half_stencil_walk_gives_the_full_walks_sums(tmp_path):
    import json

    run_script("scripts/benchmark_half_stencil.py", "--sizes", "30x20", "--threads", "1", "--repeats", "1",
               "--out", tmp_path)
    (row,) = json.loads((tmp_path / "benchmark_half_stencil.json").read_text())["results"]
    assert row["particles"] == 600 and row["max_sum"] > 0
    # each pair once, none missed or doubled (coverage; at this size every colour loop runs on one
    # thread, so this does not test the colouring against races)
    assert row["max_difference"] < 1e-5 * row["max_sum"]


def test_throughput_benchmark_fills_the_kernel_cache_before_timing(tmp_path):
    """benchmark_throughput.py at its smallest: an untimed first pass per case (so that the timed
    process loads its kernels instead of compiling them, and the compiler's memory is not counted
    per particle), then the timed case, into --out and not into the README."""
    import json

    readme = (ROOT / "README.md").read_text()
    shipped_json = (ROOT / "docs" / "benchmark_throughput.json").read_text()
    out = run_script("scripts/benchmark_throughput.py", "--sizes", "2500", "--precisions", "f32", "--steps", "2",
                     "--repeats", "1", "--jitter", "0", "--tts", "0", "--no-readme", "--out", tmp_path)
    assert "kernels in the cache" in out
    data = json.loads((tmp_path / "benchmark_throughput.json").read_text())
    assert data["warm_cache"] is True
    (r,) = data["results"]
    assert r["first_setup_s"] > 0 and r["setup_s"] > 0 and r["rate_median"] > 0
    assert 1500 < r["particles"] < 4000 and r["field_bytes_per_particle"] > 0
    assert (ROOT / "README.md").read_text() == readme
    assert (ROOT / "docs" / "benchmark_throughput.json").read_text() == shipped_json


def test_throughput_against_another_tree_takes_turns_and_writes_into_out(tmp_path):
    """benchmark_throughput.py --against: the cases of another checkout (here this one) and of this tree
    take turns; the JSON in --out has every round of both and their ratio, and the docs stay as they are."""
    import json

    shipped = (ROOT / "docs" / "benchmarks.md").read_text()
    out = run_script("scripts/benchmark_throughput.py", "--sizes", "2500", "--precisions", "f32", "--steps", "2",
                     "--repeats", "1", "--jitter", "0", "--rounds", "2", "--against", ROOT, "--out", tmp_path,
                     "--no-doc")
    assert "This tree against the other" in out
    (row,) = json.loads((tmp_path / "benchmark_throughput_against.json").read_text())["rows"]
    assert sorted(row["runs"]) == ["against", "this tree"]
    assert all(len(runs) == 2 and all(r["rate_median"] > 0 for r in runs) for runs in row["runs"].values())
    assert row["ratio_lattice"] > 0
    assert (ROOT / "docs" / "benchmarks.md").read_text() == shipped


def test_walks_benchmark_times_each_walk_on_one_and_two_threads():
    """benchmark_walks.py at a coarse spacing, with an override (the sub-grid viscosity, whose velocity
    gradient the pair-once continuity walk sums too): a row per walk with both thread counts, docs untouched."""
    shipped = (ROOT / "docs" / "benchmarks.md").read_text()
    out = run_script("scripts/benchmark_walks.py", "--dx", "0.01", "--rounds", "1", "--calls", "2", "--no-doc",
                     "--set", "numerics.sgs.enabled=true")
    assert "with numerics.sgs.enabled=true at dx = 0.01 m" in out
    for walk in ("continuity, gathering", "continuity, each pair once", "candidates only", "walls",
                 "momentum, each pair once", "momentum, gathering"):
        assert f"| {walk} | " in out
    assert (ROOT / "docs" / "benchmarks.md").read_text() == shipped


def test_reference_error_compares_front_histories():
    sys.path.insert(0, str(ROOT / "scripts"))
    import benchmark
    import numpy as np

    T = np.linspace(0.0, 3.5, 61)
    Z = 1.0 + 0.8 * T
    ref = {"T": T[(T >= 0.8) & (T <= 3.3)], "Z": (1.0 + 0.8 * T)[(T >= 0.8) & (T <= 3.3)]}
    run = {"status": "ok", "front_T": list(T), "front_Z": list(Z)}
    assert benchmark.reference_error(run, ref) == 0.0
    assert abs(benchmark.reference_error({**run, "front_Z": list(1.02 * Z)}, ref) - 0.02) < 1e-12
    # a run that stopped at T = 2 is compared at the reference's times it reached, not extrapolated
    half = {"status": "ok", "front_T": list(T[T <= 2.0]), "front_Z": list(1.05 * Z[T <= 2.0])}
    assert abs(benchmark.reference_error(half, ref) - 0.05) < 1e-12
    assert math.isnan(benchmark.reference_error({**run, "status": "unstable"}, ref))
    assert math.isnan(benchmark.reference_error({"status": "ok"}, ref))


def test_reference_says_how_its_runs_treated_the_walls():
    """The reference runs record numerics.artificial_viscosity_walls of their scene; a file from
    before the key existed had the walls in (the default, which no config set then)."""
    sys.path.insert(0, str(ROOT / "scripts"))
    import benchmark

    spec = benchmark.make_spec("dam_break", 10, 0.3, "paper", "cubic_spline", "f32", "cpu")
    shipped = benchmark.av_walls(spec)
    assert benchmark.av_walls({**spec, "overrides": ["numerics.artificial_viscosity_walls=true"]}) is True
    assert benchmark.av_walls({**spec, "overrides": ["numerics.artificial_viscosity_walls=false"]}) is False
    assert shipped is False  # configs/dam_break.yaml leaves the walls out
    old = {"runs": [{"res": 292}, {"res": 292}]}
    assert benchmark.walls_text(old) == "the walls in the artificial viscosity"
    out = {"runs": [{"artificial_viscosity_walls": False}] * 2}
    assert benchmark.walls_text(out) == "the walls out of the artificial viscosity"
    mixed = {"runs": [{"artificial_viscosity_walls": False}, {}]}
    assert benchmark.walls_text(mixed).startswith("runs with and without")


def test_front_lags_count_particle_spacings_behind_the_reference():
    sys.path.insert(0, str(ROOT / "scripts"))
    import benchmark
    import numpy as np

    T = np.linspace(0.0, 3.5, 61)
    Z = 1.0 + 0.8 * T
    inside = (T >= 0.8) & (T <= 3.3)
    ref = {"T": T[inside], "Z": Z[inside]}

    def run(res, lag, **kw):  # a front ``lag`` spacings (a/res each, Z = x/a) behind the reference
        return {"status": "ok", "res": res, "front_T": list(T), "front_Z": list(Z - lag / res), **kw}

    sel = [run(10, 2.0), run(10, 1.0), run(20, 1.5),
           run(10, 9.0, h_over_dx=2.0),          # another h/dx: not one of the config's option sets
           run(10, 9.0, status="unstable"),       # failed
           {**run(10, 9.0), "front_T": list(T[T <= 2.0]), "front_Z": list((Z - 0.9)[T <= 2.0])}]  # stopped early
    g10, g20 = benchmark.front_lags(sel, ref)
    assert (g10["res"], g10["n"], g20["res"], g20["n"]) == (10, 2, 20, 1)
    np.testing.assert_allclose(g10["rms"], (1.0, 1.5, 2.0), rtol=1e-9)
    assert abs(g10["mean"] + 1.5) < 1e-9 and abs(g10["spread"] - 0.5) < 1e-9  # std of -2 and -1
    np.testing.assert_allclose(g20["rms"], (1.5, 1.5, 1.5), rtol=1e-9)
    assert g20["spread"] is None


def test_dam_break_reference_fronts_give_error_ref(tmp_path):
    import json

    sys.path.insert(0, str(ROOT / "scripts"))
    import benchmark

    # a file from earlier reference runs: one at a coarser resolution is kept, one at this
    # resolution is replaced
    T = [0.1 * k for k in range(36)]
    earlier = {"momentum": "paper", "kernel": "cubic_spline", "precision": "f32", "arch": "cpu", "particles": 1,
               "steps": 1, "loop_s": 1.0, "threads": 1, "error": 0.05, "front_T": T,
               "front_Z": [1.0 + 0.8 * t for t in T]}
    (tmp_path / benchmark.REF_FILE).write_text(json.dumps({"meta": {"command": "earlier", "date": "2026-01-01"},
                                                           "runs": [{**earlier, "res": 4}, {**earlier, "res": 6}]}))
    run_script("scripts/benchmark.py", "--reference", "--res", "6", "--threads", "1", "--out", tmp_path)
    runs = json.loads((tmp_path / benchmark.REF_FILE).read_text())["runs"]
    assert [r["res"] for r in runs] == [4, 6, 6] and runs[0]["loop_s"] == 1.0
    assert (runs[0]["command"], runs[0]["date"]) == ("earlier", "2026-01-01")  # from the file it came from
    runs = runs[1:]
    assert [(r["momentum"], r["kernel"], r["precision"]) for r in runs] == list(benchmark.REF_OPTIONS)
    for r in runs:
        assert len(r["front_T"]) == len(r["front_Z"]) > 50 and r["front_T"] == sorted(r["front_T"])
        assert r["res"] == 6 and 0 < r["error"] < 0.2 and "--res 6" in r["command"]
    ref = benchmark.load_reference(tmp_path)
    assert ref["T"].min() >= benchmark.REF_T_RANGE[0] and ref["T"].max() <= benchmark.REF_T_RANGE[1]
    assert 0 < ref["spread"] < 0.1  # two option sets at one resolution: close, not equal
    # the finest resolution is the reference; the coarser one says how far from converged it is
    import numpy as np

    assert ref["res"] == 6 and ref["coarser"]["res"] == 4
    want = np.sqrt(np.mean(((1.0 + 0.8 * ref["T"]) / ref["Z"] - 1.0) ** 2))
    assert abs(ref["coarser"]["difference"] - want) < 1e-9 and want > 0.01
    # the quick matrix's dam break is compared with the reference in --out
    run_script("scripts/benchmark.py", "--quick", "--cases", "dam_break", "--limit", "1", "--no-gpu",
               "--out", tmp_path)
    _, rows = read_rows(tmp_path / "benchmarks_quick.csv")
    assert len(rows) == 1 and 0 < float(rows[0]["error_ref"]) < 0.2
    text = (tmp_path / "benchmarks.md").read_text()
    assert "error_ref: RMS relative difference" in text and "Pareto front (run time, error_ref)" in text
    assert "The runs at a/dx = 4 (paper/cubic/f32: 1 particles" in text and "`earlier`, 2026-01-01" in text
    assert (tmp_path / "images" / "benchmark_quick_dam_break_pareto_ref.png").is_file()
    # a batch at another h/dx, merged: the earlier run stays beside it, and the new one is no default
    run_script("scripts/benchmark.py", "--quick", "--cases", "dam_break", "--limit", "1", "--no-gpu", "--merge",
               "--h-over-dx", "2", "--kernels", "wendland_c2", "--out", tmp_path)
    _, rows = read_rows(tmp_path / "benchmarks_quick.csv")
    assert [(r["kernel"], r["h_over_dx"], r["default"]) for r in rows] == [
        ("cubic_spline", "", "True"), ("wendland_c2", "2", "False")]
    assert 0 < float(rows[1]["error_ref"]) < 0.3
    assert "paper/wendland/f32/h=2dx" in (tmp_path / "benchmarks.md").read_text()


def test_benchmark_plan_restricted_to_options_and_an_h_over_dx():
    from types import SimpleNamespace

    sys.path.insert(0, str(ROOT / "scripts"))
    import benchmark

    cases = ["hydrostatic", "dam_break", "two_layer"]  # shipped: paper, paper, hu_adams
    todo = benchmark.plan(cases, False, ["cpu"])
    args = SimpleNamespace(momenta=["shipped"], kernels=["wendland_c2"], precisions=["f32"], h_over_dx=2.0)
    got = benchmark.restricted(todo, args)
    assert len(got) == sum(len(benchmark.CASES[c]["full"]) for c in cases)
    assert {(r["case"], r["momentum"], r["kernel"], r["precision"], r["h_over_dx"], r["default"]) for r in got} == {
        (c, benchmark.SHIPPED_MOMENTUM[c], "wendland_c2", "f32", 2.0, False) for c in cases}
    assert benchmark.SHIPPED_MOMENTUM["two_layer"] != "paper"
    assert "h_over_dx=2.0" in " ".join(benchmark.common_overrides(got[0]))
    none = SimpleNamespace(momenta=None, kernels=None, precisions=None, h_over_dx=None)
    assert benchmark.restricted(todo, none) == todo


def test_merge_replaces_only_the_runs_a_batch_ran_again(tmp_path):
    """--merge: a run is replaced by one of the same case, resolution and options (h/dx included), so
    a batch cut by --kernels or --h-over-dx leaves the other runs of its cases alone; a batch whose
    runs are all replaced is dropped, and the report counts each batch's own runs."""
    import json
    from types import SimpleNamespace

    sys.path.insert(0, str(ROOT / "scripts"))
    import benchmark

    def run(case, kernel="cubic_spline", h=None, batch=None):
        r = {"case": case, "res": 10, "momentum": "paper", "kernel": kernel, "precision": "f32", "arch": "cpu",
             "background_pressure": 0.0, "shifting": 0.0, "h_over_dx": h, "error": 0.1}
        return {**r, "batch": batch} if batch else r

    old = [run("hydrostatic"), run("hydrostatic", "wendland_c2"), run("dam_break"),
           run("dam_break", "wendland_c2", 2.0, batch="at 2"), run("poiseuille", "wendland_c2", 2.0, batch="at 2")]
    batches = [{"command": "plain", "cases": ["hydrostatic", "dam_break"]}, {"command": "at 2", "h_over_dx": 2.0}]
    (tmp_path / "benchmarks.json").write_text(json.dumps({"meta": {"batches": batches}, "runs": old}))

    def merge(cases, new, command):
        args = SimpleNamespace(quick=False, out=tmp_path, cases=cases)
        rows, meta = benchmark.merged(args, [{**r, "batch": command} for r in new], {"command": command})
        return args, rows, [b["command"] for b in meta["batches"]]

    # a Wendland-only batch of the hydrostatic case: the cubic-spline run stays
    args, rows, names = merge(["hydrostatic"], [run("hydrostatic", "wendland_c2")], "wendland again")
    assert [(r["case"], r["kernel"], r.get("batch")) for r in rows] == [
        ("hydrostatic", "cubic_spline", None), ("dam_break", "cubic_spline", None),
        ("dam_break", "wendland_c2", "at 2"), ("poiseuille", "wendland_c2", "at 2"),
        ("hydrostatic", "wendland_c2", "wendland again")]
    assert names == ["plain", "at 2", "wendland again"]
    assert args.cases == ["hydrostatic", "poiseuille", "dam_break"]
    # both runs of the batch at h/dx = 2 again: that batch goes, the runs at the config's h/dx stay
    _, rows, names = merge(["dam_break", "poiseuille"], [run("dam_break", "wendland_c2", 2.0),
                                                          run("poiseuille", "wendland_c2", 2.0)], "at 2, again")
    assert names == ["plain", "at 2, again"]
    assert sum(r.get("h_over_dx") is None for r in rows) == 3
    # the report counts the runs of each batch: by the batch they carry, or for an older batch whose
    # runs carry none, by its cases and h/dx
    assert benchmark.batch_run_count({"command": "at 2, again"}, rows, 2) == 2
    assert benchmark.batch_run_count(batches[0], rows, 2) == 3  # its three runs at the config's h/dx
    assert benchmark.batch_run_count({"command": "alone"}, rows, 1) == len(rows)


def test_a_cut_of_the_matrix_with_no_run_writes_nothing(tmp_path):
    proc = subprocess.run([sys.executable, "scripts/benchmark.py", "--cases", "two_layer", "--momenta", "textbook",
                           "--no-gpu", "--out", str(tmp_path)], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 2 and "no run of the matrix" in proc.stderr
    assert list(tmp_path.iterdir()) == []


def test_cli_against_another_tree_takes_turns_and_writes_into_out(tmp_path):
    """benchmark_against.py: the CLI of another checkout (here this one) and of this tree on a shipped scene,
    taking turns; the JSON in --out holds every run of both with summary.json's numbers, the docs stay."""
    import json

    shipped = (ROOT / "docs" / "benchmarks.md").read_text()
    out = run_script("scripts/benchmark_against.py", "--against", ROOT, "--config", "hydrostatic.yaml",
                     "--set", "numerics.dx=0.05", "--set", "numerics.t_end=0.02", "--rounds", "2", "--threads", "1",
                     "--out", tmp_path, "--no-doc")
    assert "This tree against the other" in out and out.count("| this tree (") == 1
    data = json.loads((tmp_path / "benchmark_against_hydrostatic.json").read_text())
    assert sorted(data["runs"]) == ["against", "this tree"]
    for runs in data["runs"].values():
        assert len(runs) == 2
        assert all(r["status"] == "ok" and r["particle_steps_per_s"] > 0 and r["steps"] > 0 for r in runs)
    assert data["runs"]["against"][0]["steps"] == data["runs"]["this tree"][0]["steps"]  # the same code
    assert data["ratio"] > 0 and "runtime.threads=1" in data["sets"]
    assert (ROOT / "docs" / "benchmarks.md").read_text() == shipped


def test_cli_against_cold_runs_each_from_an_empty_kernel_cache(tmp_path):
    """benchmark_against.py --cold: no untimed run, every run compiles into a kernel cache of its own, and the
    set-up times are in the table and the JSON; --this-set reaches this tree's runs only."""
    import json

    out = run_script("scripts/benchmark_against.py", "--against", ROOT, "--config", "hydrostatic.yaml",
                     "--set", "numerics.dx=0.05", "--set", "numerics.t_end=0.01", "--rounds", "1", "--threads", "1",
                     "--cold", "--this-set", "runtime.pair_walk=gather", "--out", tmp_path, "--no-doc")
    assert "two settings of this checkout side by side" in out
    (row,) = [line for line in out.splitlines() if line.startswith("| this tree (")]
    assert "`runtime.pair_walk=gather`" in row  # the row names what this tree's runs changed
    data = json.loads((tmp_path / "benchmark_against_hydrostatic.json").read_text())
    assert data["cli_runs"] == 2  # one timed run per tree, no untimed run to fill a cache
    (other,), (this,) = data["runs"]["against"], data["runs"]["this tree"]
    assert this["pair_walk"] == "gather" and other["pair_walk"] == "once"  # --this-set reached this tree only
    for r in (other, this):
        # each run compiled into a cache of its own: the variable reached the CLI's Taichi
        assert r["kernel_cache_files"] > 0 and r["setup_s"] > 0


def test_cli_against_stops_with_the_failing_runs_message(tmp_path):
    """A run that the other checkout's CLI refuses ends the comparison with exit code 1 and that CLI's own
    message. (This tree's config and overrides are checked before any run, exit 2; the other tree's schema may
    differ, so its refusals come from its runs.) The other tree here is this package beside a copy of the config
    with a spacing its CLI refuses."""
    import yaml

    other = tmp_path / "other"
    (other / "configs").mkdir(parents=True)
    (other / "sph_taichi").symlink_to(ROOT / "sph_taichi")
    config = yaml.safe_load((ROOT / "configs" / "hydrostatic.yaml").read_text())
    config["numerics"]["dx"] = -1
    (other / "configs" / "hydrostatic.yaml").write_text(yaml.safe_dump(config))
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "scripts/benchmark_against.py", "--against", str(other), "--config",
                           "hydrostatic.yaml", "--rounds", "1", "--out", str(out), "--no-doc"],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 1, proc.stderr
    assert "exited with 2" in proc.stderr and "numerics.dx" in proc.stderr and "got -1" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists() or not list(out.iterdir())


def test_matrix_report_flags_other_work_from_the_load_average_beyond_its_own_runs():
    """The load average at the end counts the batch's own runs (one single-threaded process per job):
    only load beyond them, or any load before the batch started, marks its wall times as indicative."""
    sys.path.insert(0, str(ROOT / "scripts"))
    import benchmark

    assert not benchmark.other_work({"load_start": 0.36, "load_end": 1.00, "jobs": 1})
    assert benchmark.other_work({"load_start": 0.36, "load_end": 1.70, "jobs": 1})
    assert not benchmark.other_work({"load_start": 0.2, "load_end": 2.3, "jobs": 2})
    assert benchmark.other_work({"load_start": 0.2, "load_end": 2.7, "jobs": 2})
    assert benchmark.other_work({"load_start": 0.9, "load_end": 0.9, "jobs": 1})


def test_spacing_stats_count_the_water_particles_in_close_pairs():
    import numpy as np

    sys.path.insert(0, str(ROOT / "scripts"))
    import benchmark_h_over_dx as study

    dx = 0.01
    g = np.stack(np.meshgrid(np.arange(10), np.arange(10), indexing="ij"), -1).reshape(-1, 2) * dx
    x = g.astype(float).copy()
    x[0] = x[1] + [0.0, -0.3 * dx]  # one particle moved to 0.3 dx below its neighbour
    kind = np.zeros(len(x), dtype=np.int32)
    walls = np.array([[-dx, 0.0], [-dx, 0.35 * dx]])  # walls are not water: their pair is not counted
    snap = {"x": np.concatenate([x, walls]), "kind": np.concatenate([kind, [1, 1]])}
    got = study.spacing_stats(snap, dx)
    assert got["close"] == 2 / 100
    assert abs(got["median"] - 1.0) < 1e-12
    lattice = study.spacing_stats({"x": g.astype(float), "kind": kind}, dx)
    assert lattice["close"] == 0.0 and abs(lattice["p1"] - 1.0) < 1e-12
    phase = np.zeros(len(x), dtype=np.int32)
    phase[0] = 1  # the moved particle is air: the water has no close pair left
    water = study.spacing_stats({"x": x, "kind": kind, "phase": phase}, dx, phase=0)
    assert water["close"] == 0.0


def test_h_over_dx_pairing_in_another_scene_writes_its_own_section(tmp_path):
    import json

    out = run_script("scripts/benchmark_h_over_dx.py", "--pairing-config", "dam_break_obstacle.yaml", "--h", 1.3,
                     "--kernels", "cubic_spline", "--set", "numerics.dx=0.02", "--out", tmp_path)
    (rec,) = json.loads((tmp_path / "benchmark_h_over_dx_dam_break_obstacle.json").read_text())["results"]["pairing"]
    assert rec["status"] == "ok" and rec["config"] == "dam_break_obstacle.yaml" and rec["default"] is False
    assert [s["t"] for s in rec["spacing"]] == [0.0, 0.1, 0.2, 0.3]
    assert "`configs/dam_break_obstacle.yaml` at its own dx (0.02 m)" in out
    code = subprocess.run([sys.executable, "scripts/benchmark_h_over_dx.py", "--pairing-config", "nothing.yaml",
                           "--out", tmp_path], capture_output=True, text=True, cwd=ROOT).returncode
    assert code == 2
    bad = subprocess.run([sys.executable, "scripts/benchmark_h_over_dx.py", "--pairing-config",
                          "dam_break_obstacle.yaml", "--set", "numerics.dx=-1", "--out", tmp_path],
                         capture_output=True, text=True, cwd=ROOT)
    assert bad.returncode == 2 and "numerics.dx" in bad.stderr and "Traceback" not in bad.stderr


def test_h_over_dx_study_marks_the_config_value_shipped_and_writes_into_out(tmp_path):
    import json
    import shutil

    sys.path.insert(0, str(ROOT / "scripts"))
    import benchmark_h_over_dx as study

    ship = study.config_h_over_dx()
    rows = study.specs([ship, ship + 0.1], ["cubic_spline", "wendland_c2"], [10])
    assert [(r["kernel"], r["h_over_dx"], r["default"]) for r in rows] == [
        ("cubic_spline", ship, True), ("wendland_c2", ship, False),
        ("cubic_spline", ship + 0.1, False), ("wendland_c2", ship + 0.1, False)]
    control = study.specs([ship], ["cubic_spline"], [10], ["numerics.artificial_viscosity=0.01"])
    assert [(r["default"], r["overrides"]) for r in control] == [(False, ["numerics.artificial_viscosity=0.01"])]
    shutil.copy(ROOT / "docs" / "dam_break_reference.json", tmp_path)
    out = run_script("scripts/benchmark_h_over_dx.py", "--h", ship, "--kernels", "cubic_spline", "--res", 10,
                     "--pairing-res", 10, "--out", tmp_path)
    data = json.loads((tmp_path / "benchmark_h_over_dx.json").read_text())["results"]
    (front,), (pairing,) = data["fronts"], data["pairing"]
    assert front["status"] == "ok" and front["h_over_dx"] == ship
    assert 0 < front["error_ref"] < 0.5 and -10 < front["lag_dx"] < 0  # a coarse front trails the converged one
    assert [s["t"] for s in pairing["spacing"]] == [0.0, 0.1, 0.2, 0.3]
    assert pairing["spacing"][0]["close"] == 0.0  # the initial lattice
    assert all(0.0 <= s["close"] <= 1.0 and 0.0 < s["p1"] <= 1.0 for s in pairing["spacing"])
    assert "(shipped)" in out and (tmp_path / "images" / "benchmark_h_over_dx.png").exists()
    assert "## The smoothing length" in (tmp_path / "benchmarks.md").read_text()


def test_integrator_benchmark_times_both_integrators_and_writes_into_out(tmp_path):
    import json

    run_script("scripts/benchmark_integrator.py", "--sizes", "0.012", "--threads", "1", "--steps", "2",
               "--rounds", "1", "--out", tmp_path)
    (row,) = json.loads((tmp_path / "benchmark_integrator.json").read_text())["results"]
    assert row["threads"] == 1 and row["particles"] > 0
    assert all(math.isfinite(row["ms_median"][m]) and row["ms_median"][m] > 0 for m in ("midpoint", "verlet"))
    # verlet's cells are 2h + 0.05h against 2h + 0.3h, and it keeps the velocity and density of the step before
    assert row["cell_sizes"]["verlet"][0] < row["cell_sizes"]["midpoint"][0]
    assert row["bytes_per_particle"]["verlet"] > row["bytes_per_particle"]["midpoint"]
    # the lagged damping keeps this walk's damping and the one before: two more vectors
    assert row["bytes_per_particle"]["verlet_lagged"] == row["bytes_per_particle"]["verlet"] + 2 * 2 * 4
    assert math.isfinite(row["ms_median"]["verlet_lagged"])
    assert "<!-- integrator:begin -->" in (tmp_path / "benchmarks.md").read_text()


def test_integrator_stability_finds_the_textbook_limits():
    """The linear analysis gives the known limits: the kick-drift-kick step keeps a sound wave up to omega dt
    = 2, the two-step leapfrog up to 1; damping makes the leapfrog's odd-even mode grow at once, and the
    one-walk predictor-corrector lets the wave grow at any step."""
    sys.path.insert(0, str(ROOT / "scripts"))
    import integrator_stability as st

    schemes = {name: (make, steps) for name, make, steps in st.SCHEMES}

    def limit(name, zeta):
        make, steps = schemes[name]
        return st.stable_up_to(make, zeta, steps)

    assert abs(limit("midpoint (two walks)", 0.0) - 2.0) <= 0.01
    assert abs(limit("verlet, no filter, no Euler step", 0.0) - 1.0) <= 0.01
    assert limit("verlet, no filter, no Euler step", 0.02) == 0.0
    assert limit("predictor-corrector, one walk", 0.0) == 0.0
    assert 0.9 <= limit("verlet, filter nu = 0.05", 0.02) < 1.0
    out = run_script("scripts/integrator_stability.py", "--no-doc")
    assert "| midpoint (two walks) | 0 | 1.0000 |" in out


def test_throughput_text_names_the_h_over_dx_its_runs_had():
    sys.path.insert(0, str(ROOT / "scripts"))
    import benchmark_throughput

    assert benchmark_throughput.h_text([{"h_over_dx": 1.2}, {"h_over_dx": 1.2 + 1e-12}]) == "1.2"
    assert benchmark_throughput.h_text([{"h_over_dx": 1.3}, {"h_over_dx": 1.2}]) == "1.2 / 1.3"


def test_repeats_dominance_needs_more_than_the_spread_of_the_starts():
    sys.path.insert(0, str(ROOT / "scripts"))
    import benchmark_repeats as rep

    def s(err, sd, run, n=3):
        return {"error_ref": err, "error_ref_sd": sd, "error_ref_n": n, "run_s": run}

    ship = s(0.0053, 0.0010, 30.0)
    # lower mean error, same time, but within twice the standard error of the difference: not dominated
    assert not rep.dominates(s(0.0040, 0.0010, 30.0), ship)
    # lower by more than twice that standard error at the same time: dominated
    assert rep.dominates(s(0.0020, 0.0002, 30.0), ship)
    # the same error, clearly faster: dominated; clearly slower and better: not
    assert rep.dominates(s(0.0053, 0.0010, 20.0), ship)
    assert not rep.dominates(s(0.0020, 0.0002, 40.0), ship)
    # one start has no spread: no verdict against it
    assert not rep.dominates(s(0.0020, float("nan"), 20.0, n=1), ship)
    assert rep.mean_sd([1.0, 3.0, float("nan")]) == (2.0, 2.0 ** 0.5, 2)


def test_repeats_perturbed_start_changes_the_front_and_writes_its_section(tmp_path):
    import json
    import shutil

    shutil.copy(ROOT / "docs" / "dam_break_reference.json", tmp_path)
    out = run_script("scripts/benchmark_repeats.py", "--res", 10, "--repeats", 2, "--momenta", "paper",
                     "--kernels", "cubic_spline", "--precisions", "f32", "--jobs", 1, "--out", tmp_path)
    data = json.loads((tmp_path / "benchmark_repeats.json").read_text())["results"]
    lattice, perturbed = sorted(data["runs"], key=lambda r: r["seed"])
    assert (lattice["seed"], lattice["jitter"], perturbed["seed"], perturbed["jitter"]) == (0, 0.0, 1, 0.01)
    assert lattice["status"] == perturbed["status"] == "ok"
    # the perturbation reaches the run: its front differs, by less than the coarse run's own error
    assert lattice["error_ref"] != perturbed["error_ref"]
    assert abs(lattice["error_ref"] - perturbed["error_ref"]) < 0.5 * lattice["error_ref"]
    (one,) = data["sets"]
    assert one["default"] and one["ok"] == 2
    assert abs(one["error_ref"] - 0.5 * (lattice["error_ref"] + perturbed["error_ref"])) < 1e-12
    assert one["error_ref_lattice"] == lattice["error_ref"]
    assert "no set dominates it (the lowest mean of all sets)" in out  # the only set
    assert "the Martin and Moyce error" in out
    section = (tmp_path / "benchmarks.md").read_text()
    assert "## The dam-break matrix from several starts" in section
    assert (tmp_path / "images" / "benchmark_repeats.png").exists()
    assert data["meta"]["repeats"] == 2 and data["meta"]["command"].startswith("python scripts/benchmark_repeats.py")
    (tmp_path / "benchmarks.md").unlink()  # the section again from the JSON alone
    run_script("scripts/benchmark_repeats.py", "--report-only", "--out", tmp_path)
    assert (tmp_path / "benchmarks.md").read_text() == section
    bad = subprocess.run([sys.executable, "scripts/benchmark_repeats.py", "--repeats", "1", "--out", tmp_path],
                         capture_output=True, text=True, cwd=ROOT)
    assert bad.returncode == 2 and "--repeats" in bad.stderr and "Traceback" not in bad.stderr


def test_two_phase_validation_counts_the_water_pairs_at_its_times_only():
    import numpy as np

    sys.path.insert(0, str(ROOT / "scripts"))
    import validate_two_phase as v

    dx = 0.01
    g = np.arange(10) * dx
    x = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
    x[1] = x[0] + [0.2 * dx, 0.0]  # one close pair of water particles
    phase = np.zeros(len(x), dtype=np.int32)
    phase[50:] = 1  # the air half: not counted
    snap = {"x": x, "kind": np.zeros(len(x), dtype=np.int32), "phase": phase}
    pairing = {}
    v.note_pairing(pairing, 0.1, snap, dx)  # not one of the times
    assert pairing == {}
    v.note_pairing(pairing, 0.2 + 1e-9, snap, dx)
    assert pairing == {0.2: 2 / 50}
    x[1] = x[0] + [dx, 0.0]
    v.note_pairing(pairing, 0.2 + 4e-4, snap, dx)  # the first output at that time is kept
    assert pairing == {0.2: 2 / 50}


def test_validate_two_layer_writes_where_doc_and_images_say_and_nothing_with_no_doc(tmp_path):
    """validate_two_layer.py at a coarse dx for a few hundredths of a second: --doc and --images take the section
    and the figure (the doc's link reaches the figure from the doc's folder), --no-doc writes neither, and the
    shipped docs are left alone by both."""
    shipped = (ROOT / "docs" / "validation.md").read_bytes()
    doc, images = tmp_path / "notes" / "v.md", tmp_path / "figures"
    out = run_script("scripts/validate_two_layer.py", "--dx", "0.04", "--t-end", "0.02", "--doc", doc, "--images",
                     images)
    text = doc.read_text()
    assert "<!-- two_layer:begin -->" in text and "| interface spread / dx |" in text
    assert "![two-layer tank](../figures/two_layer.png)" in text and (images / "two_layer.png").is_file()
    assert f"--doc {doc}" in text  # the command that made it
    assert f"updated {doc}" in out
    quiet = tmp_path / "quiet"
    out = run_script("scripts/validate_two_layer.py", "--dx", "0.04", "--t-end", "0.02", "--no-doc", "--doc",
                     quiet / "v.md", "--images", quiet / "figures")
    assert "| interface spread / dx |" in out and "updated" not in out and not quiet.exists()
    assert (ROOT / "docs" / "validation.md").read_bytes() == shipped


def test_validate_stepped_channel_reuse_writes_where_doc_and_images_say(tmp_path):
    """validate_stepped_channel.py --reuse on a three-step run of the 2.5 cm config (the shipped-configs test's
    command, so its kernels are in the cache): the section and the profile figure go to --doc and --images,
    the doc's link reaching the figure from the doc's folder, and --no-doc prints the section and writes
    nothing."""
    from conftest import run_cli

    code, _, stderr = run_cli(ROOT / "configs" / "stepped_channel_d025.yaml", "--out",
                              tmp_path / "runs" / "stepped_channel_d025", "--quiet", "--set", "numerics.max_steps=3")
    assert code == 0, stderr
    shipped = (ROOT / "docs" / "validation.md").read_bytes()
    doc, images = tmp_path / "notes" / "v.md", tmp_path / "figures"
    common = ["--reuse", "--runs", tmp_path / "runs", "--depths", "025"]
    out = run_script("scripts/validate_stepped_channel.py", *common, "--doc", doc, "--images", images)
    text = doc.read_text()
    assert "<!-- stepped_channel:begin -->" in text and "## Stepped channel" in text
    assert "![profiles](../figures/stepped_channel_profiles.png)" in text
    assert (images / "stepped_channel_profiles.png").is_file() and f"updated {doc}" in out
    out = run_script("scripts/validate_stepped_channel.py", *common, "--no-doc", "--doc", tmp_path / "no.md",
                     "--images", tmp_path / "no_figures")
    assert "## Stepped channel" in out and "updated" not in out
    assert not (tmp_path / "no.md").exists() and not (tmp_path / "no_figures").exists()
    assert (ROOT / "docs" / "validation.md").read_bytes() == shipped


def test_validate_two_phase_reuse_writes_where_doc_and_images_say(tmp_path):
    """validate_two_phase.py --reuse on three-step runs of the obstacle scenes (the shipped-configs test's
    commands, so their kernels are in the cache; the 1:100 case is a copy of the 1:1000 run): the section and
    the front figure go to --doc and --images with links from the doc's folder, a case without stills says so
    instead of linking pictures that are not there, and --no-doc prints the section and writes nothing."""
    import shutil

    from conftest import run_cli

    runs = tmp_path / "runs"
    for config, tag in (("dam_break_obstacle.yaml", "single_phase"), ("dam_break_obstacle_two_phase.yaml",
                                                                      "two_phase_11000")):
        code, _, stderr = run_cli(ROOT / "configs" / config, "--out", runs / tag, "--quiet", "--set",
                                  "numerics.max_steps=3")
        assert code == 0, stderr
    shutil.copytree(runs / "two_phase_11000", runs / "two_phase_1100")
    shipped = (ROOT / "docs" / "validation.md").read_bytes()
    doc, images = tmp_path / "notes" / "v.md", tmp_path / "figures"
    out = run_script("scripts/validate_two_phase.py", "--reuse", "--skip-rt", "--runs", runs, "--doc", doc,
                     "--images", images)
    text = doc.read_text()
    assert "<!-- two_phase:begin -->" in text and "| single phase | ok |" in text
    assert "![fronts](../figures/two_phase_front.png)" in text and (images / "two_phase_front.png").is_file()
    assert "single phase: no stills" in text and "two phase 1:100: no stills" in text
    assert f"updated {doc}" in out
    out = run_script("scripts/validate_two_phase.py", "--reuse", "--skip-rt", "--runs", runs, "--no-doc", "--doc",
                     tmp_path / "no.md", "--images", tmp_path / "no_figures")
    assert "| single phase | ok |" in out and "updated" not in out
    assert not (tmp_path / "no.md").exists() and not (tmp_path / "no_figures").exists()
    assert (ROOT / "docs" / "validation.md").read_bytes() == shipped


def test_stress_two_phase_reports_into_out_and_refuses_an_empty_report(tmp_path):
    """stress_two_phase.py --report-only from a partial map kept in --out (two runs of the quick map, written by
    hand): the CSV, the map and the stability.md section go to --out, the section names the CSV there and the
    shipped docs are left alone; with no runs to report it is a usage error that writes nothing."""
    sys.path.insert(0, str(ROOT / "scripts"))
    import stress_two_phase as s2p

    shipped = (ROOT / "docs" / "stability.md").read_bytes()
    out = tmp_path / "map"
    out.mkdir()
    base = {"form": "paper", "cfl": 0.2, "status": "ok", "reason": "", "failed_phase": "", "spread_dx": 0.1,
            "speed_c0": 1e-3, "mixed": 0, "mass_error": 0.0, "air_removed": 0, "n_air": 100, "steps": 50,
            "particles": 400, "wall_s": 3.0}
    rows = [dict(base, scene="two_layer", ratio=1000, dx=0.02, t_reached=0.5),
            dict(base, scene="dam_break", ratio=1000, dx=0.0146, t_reached=0.21, status="unstable",
                 reason="density out of range")]
    with open(out / "stability_two_phase_quick.partial.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=s2p.COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    printed = run_script("scripts/stress_two_phase.py", "--quick", "--report-only", "--out", out)
    assert "report of 2 of the" in printed
    _, kept = read_rows(out / "stability_two_phase_quick.csv")
    assert sorted((r["scene"], r["status"]) for r in kept) == [("dam_break", "unstable"), ("two_layer", "ok")]
    assert (out / "images" / "stability_map_quick.png").is_file()
    section = (out / "stability.md").read_text()
    assert "<!-- two_phase_quick:begin -->" in section and "Interrupted map: 2 of the" in section
    assert f"`{out.as_posix()}/stability_two_phase_quick.csv`" in section
    assert "--out" in section and (ROOT / "docs" / "stability.md").read_bytes() == shipped
    empty = tmp_path / "empty"
    proc = subprocess.run([sys.executable, "scripts/stress_two_phase.py", "--quick", "--report-only", "--out", empty],
                          cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 2 and "--report-only: no runs to report" in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr and not empty.exists()


def test_a_missing_reference_table_is_named_with_where_it_was_looked_for(tmp_path):
    """The reference data lies in ../shared/data beside the project, or where SPH_TAICHI_DATA says: a table that
    is not there is named with the folder and the variable, and a script (through scripts/_common) exits 2 with
    that line, no traceback (a clone without ../shared beside it failed with a bare FileNotFoundError)."""
    code = ("import sys; sys.path.insert(0, 'scripts'); import _common; from sph_taichi.analysis import data_path; "
            "data_path('hydrostatic_tank_adami2012.csv')")
    env = dict(os.environ, SPH_TAICHI_DATA=str(tmp_path / "nowhere"))
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert (f"the reference table hydrostatic_tank_adami2012.csv is not in {tmp_path / 'nowhere'}" in proc.stderr
            and "set SPH_TAICHI_DATA" in proc.stderr), proc.stderr
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                          env={k: v for k, v in os.environ.items() if k != "SPH_TAICHI_DATA"})
    assert proc.returncode == 0, proc.stderr  # the shared folder beside the project holds it


def test_stress_two_phase_loads_every_ratio_and_records_a_refused_scene():
    """Every scene of the map loads at every density ratio, 1 (both phases water) included, and a case whose
    scene the validation refuses comes back as an 'error' row naming the key, not as an exception that ends the
    map (the worker pool would re-raise it)."""
    sys.path.insert(0, str(ROOT / "scripts"))
    import stress_two_phase as s2p
    from sph_taichi.config import load_scene

    for name, spec in s2p.SCENES.items():
        for ratio in s2p.RATIOS:
            load_scene(ROOT / spec["config"], s2p.overrides_for(name, s2p.FORMS["paper"], ratio, 0.2, spec["dx"][0]))
    rec = s2p.run_case({"scene": "two_layer", "form": "paper", "ratio": 1000, "cfl": 0.2, "dx": -0.02})
    assert rec["status"] == "error" and "numerics.dx" in rec["reason"], rec


def test_stepped_channel_terminal_reports_every_window_and_reuses_its_runs(tmp_path):
    """stepped_channel_terminal.py for a few hundredths of a second: a probe per window in the run's config,
    a table row per window, the same table again from --reuse without running, and bad windows exit 2."""
    import yaml

    args = ["--runs", tmp_path, "--t-end", "0.03", "--windows", "0.01:0.02,0.02:0.03", "--interval", "0.01",
            "--variant", "shipped=", "--no-doc"]
    out = run_script("scripts/stepped_channel_terminal.py", *args)
    config = yaml.safe_load((tmp_path / "shipped" / "config.yaml").read_text())
    assert [p["average"] for p in config["probes"]] == [[0.01, 0.02], [0.02, 0.03]]
    assert config["numerics"]["t_end"] == 0.03 and config["render"] is None
    first = out.split("The same windows against the flow's own discharge")[0]  # the table at the inflow's dc
    rows = [line for line in first.splitlines() if line.startswith("| shipped |")]
    assert [r.split(" | ")[1] for r in rows] == ["0.01 to 0.02", "0.02 to 0.03"]
    assert "status ok, t = 0.03 s" in out and "(Ohtsu 0.180)" in out
    # the cavities start full of air: the particles' volume fills their area, so next to nothing is empty
    assert first.split("| air in the cavities | ")[1].startswith(
        "of it refilled there | cavities empty | air in the water |")
    empty = [float(r.split(" | ")[11].rstrip(" %")) for r in rows]
    assert all(abs(e) < 3.0 for e in empty), empty
    # the cavities' air is still the start's, not the refill's
    refilled = [float(r.split(" | ")[10].rstrip(" %")) for r in rows]
    assert all(0 <= v < 5.0 for v in refilled), refilled
    # the air starts on the water's lattice, outside it: next to none of it inside the water's bulk
    in_water = [float(r.split(" | ")[12].rstrip(" |")) for r in rows]
    assert all(0 <= v < 0.02 for v in in_water), in_water
    again = run_script("scripts/stepped_channel_terminal.py", *args, "--reuse")
    assert [line for line in again.splitlines() if line.startswith("| shipped |")] == [
        line for line in out.splitlines() if line.startswith("| shipped |")]
    assert "shipped: " not in again.split("##")[0]  # no run announced
    # a run that stopped within a window (its diagnostics cut at t = 0.025 s): that window's measures and its
    # end's kinetic energy are not there, rather than the last values held on
    diag = tmp_path / "shipped" / "diagnostics.csv"
    lines = diag.read_text().splitlines()
    t_col = lines[0].split(",").index("t")
    diag.write_text("\n".join([lines[0]] + [ln for ln in lines[1:] if float(ln.split(",")[t_col]) <= 0.025]) + "\n")
    cut = run_script("scripts/stepped_channel_terminal.py", *args, "--reuse")
    cut_rows = [line for line in cut.split("The same windows")[0].splitlines() if line.startswith("| shipped |")]
    assert cut_rows[0] == rows[0]
    ke = cut_rows[1].split(" | ")[8]
    assert ke.endswith(" / -") and not ke.startswith("-"), cut_rows[1]
    assert cut_rows[1].split(" | ")[2:8] == ["-"] * 6
    proc = subprocess.run([sys.executable, "scripts/stepped_channel_terminal.py", "--runs", tmp_path, "--windows",
                           "3:2"], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 2 and "--windows '3:2'" in proc.stderr


@pytest.mark.parametrize("depth", ["025", "080", "180"])
def test_stepped_channel_terminal_default_variants_load_with_every_stepped_config(depth):
    """The script's default variants are valid scenes on each stepped-channel config: the shipped one and the
    refill turned the other way (norefill also clears air.refill_max_fill and refill_open, which are refused
    without the refill; refill sets all three)."""
    sys.path.insert(0, str(ROOT / "scripts"))
    import stepped_channel_terminal as sct

    from sph_taichi.config import load_scene

    config = f"stepped_channel_d{depth}"
    variants: dict[str, list[str]] = {}
    for item in sct.default_variants(config):
        label, _, override = item.partition("=")
        variants.setdefault(label, []).extend([override] if override else [])
    shipped = load_scene(ROOT / "configs" / f"{config}.yaml", variants.pop("shipped"))
    assert len(variants) == 1
    (label, overrides), = variants.items()
    other = load_scene(ROOT / "configs" / f"{config}.yaml", overrides)
    assert label == ("norefill" if shipped.air.refill_every is not None else "refill")
    assert (other.air.refill_every is None) != (shipped.air.refill_every is None)
    assert other.air.refill_open == (other.air.refill_every is not None)


def test_cavity_air_counts_as_refilled_only_air_first_seen_inside_the_cavities_after_the_start(tmp_path):
    """Three synthetic frames: air in a cavity from the start (A), air that flows in (B, D) and air that first
    appears inside a cavity after the start (C, as the refill would put it): only C counts, by volume."""
    import json

    import numpy as np

    sys.path.insert(0, str(ROOT / "scripts"))
    import validate_stepped_channel as vsc

    from sph_taichi.output.vtk import write_pvd, write_vtp

    geo = {"S": 0.05, "l": 0.175, "origin": [0.0, 0.0]}
    volume = {0: 1.0, 1: 1.0, 2: 2.0, 3: 4.0, 4: 8.0}  # id -> m / rho (id 0: the water)
    frames = [{0: (0.1, 0.02), 1: (0.02, -0.04), 2: (0.1, 0.05)},
              {0: (0.1, 0.02), 1: (0.02, -0.04), 2: (0.03, -0.045), 3: (0.05, -0.04), 4: (0.1, 0.06)},
              {0: (0.1, 0.02), 1: (0.02, -0.04), 2: (0.03, -0.045), 3: (0.05, -0.04), 4: (0.06, -0.045)}]
    (tmp_path / "params.json").write_text(json.dumps({"h": 0.005, "kernel": "cubic_spline"}))
    entries = []
    for k, fr in enumerate(frames):
        ids = np.array(sorted(fr), dtype=np.int32)
        pts = np.array([[*fr[i], 0.0] for i in ids])
        write_vtp(tmp_path / f"f{k}.vtp", pts, {
            "kind": np.zeros(len(ids), np.int32), "phase": (ids > 0).astype(np.int32), "id": ids,
            "mass": np.array([volume[i] for i in ids]), "density": np.ones(len(ids))})
        entries.append((0.1 * k, f"f{k}.vtp"))
    write_pvd(tmp_path / "series.pvd", entries)
    cav = vsc.cavity_air(tmp_path, geo)
    np.testing.assert_allclose(cav["born_in"], [0.0, 4.0 / 7.0, 4.0 / 15.0])
    np.testing.assert_allclose(cav["air"], [1.0, 1.0, 1.0])  # no water in the cavities


def test_stepped_channel_profile_measures_take_y90_above_the_water_not_at_an_air_pocket_below_it():
    """Air over a cavity at the pseudo-bottom (C >= 0.9 at the line's lowest points) is not the surface:
    Y90 is the crossing above the water, and a line that is air from the bottom up has none."""
    sys.path.insert(0, str(ROOT / "scripts"))
    import numpy as np
    import validate_stepped_channel as vsc

    geo = {"S": 0.05, "l": 0.175, "origin": [0.0, 0.0]}
    cos = math.cos(math.atan(0.05 / 0.175))
    yp = np.linspace(0.0, 0.2, 41)  # 5 mm apart along the normal to the pseudo-bottom
    C = np.where(yp < 0.1, 0.0, np.minimum(1.0, (yp - 0.1) / 0.02))  # water to 0.1, C = 0.9 at 0.118
    plain = {"x": np.zeros_like(yp), "y": yp / cos, "air_concentration": C}
    pm = vsc.profile_measures(plain, geo)
    assert pm["Y90"] == pytest.approx(0.118) and pm["dw"] == pytest.approx(0.1 + 0.018 * 0.55, rel=1e-6)

    pocket = dict(plain, air_concentration=np.where(yp <= 0.005, 0.95, C))  # air in the lowest 5 mm
    pp = vsc.profile_measures(pocket, geo)
    assert pp["Y90"] == pytest.approx(0.118)
    # the pocket's air is not water: 0.95 over 5 mm and its linear fall to 0 over the next 5 mm
    assert pp["dw"] == pytest.approx(pm["dw"] - 0.95 * 0.0075, rel=1e-6)
    assert pp["Ce"] > pm["Ce"]

    air = dict(plain, air_concentration=np.ones_like(yp))
    assert math.isnan(vsc.profile_measures(air, geo)["Y90"])


TRACE_CASE = ["configs/dam_break.yaml", "--set", "numerics.dx=0.008", "--set", "numerics.integrator=verlet",
              "--set", "numerics.link_cell_skin=0.05", "--set", "numerics.cfl=1.0", "--set", "numerics.t_end=0.3"]


def test_trace_reads_the_period_and_growth_of_a_growing_oscillation():
    """The reading of a trace: a period-4 oscillation growing by 1.2 per step on a slow drift is read as
    such, and a period-6 one growing by 1.05 as that; the leapfrog's omega dt for a growth inverts the
    analysis' own growth."""
    sys.path.insert(0, str(ROOT / "scripts"))
    import integrator_stability as st
    import trace_particle as tp

    steps = range(40)
    for period, growth in ((4, 1.2), (6, 1.05)):
        series = [1.0 + 1e-4 * k + 1e-3 * growth ** k * math.cos(2 * math.pi * k / period + 0.3) for k in steps]
        got_period, got_growth = tp.period_and_growth(series)
        assert abs(got_period - period) <= 0.3, (period, got_period)
        assert abs(got_growth - growth) <= 0.02, (growth, got_growth)
    y, p = tp.leapfrog_omega_dt(1.2, 0.05)
    g = max(abs(st.np.linalg.eigvals(st.leapfrog_filter(y, tp.ZETA, 0.05))))
    assert abs(g - 1.2) <= 0.01 and 3.5 <= p <= 4.5
    assert math.isnan(tp.leapfrog_omega_dt(0.99, 0.05)[0])


def test_trace_replays_the_guards_particle_up_to_its_failure(tmp_path):
    """A coarse dam break that the leapfrog cannot hold at CFL 1: the second pass fails at the guard's step on
    the guard's particle, and the trace's last row is the state the guard reported."""
    out = run_script("scripts/trace_particle.py", *TRACE_CASE, "--steps", "30", "--window", "20",
                     "--out", tmp_path / "trace")
    assert "the second pass stopped at the same step on the same particle" in out
    guard = next(line for line in out.splitlines() if line.startswith("unstable at"))
    step = int(guard.split("(step ")[1].split(")")[0])
    rho = float(guard.split("rho = ")[1].split(" kg")[0])
    _, rows = read_rows(tmp_path / "trace" / "trace.csv")
    assert len(rows) == min(30, step)
    assert int(rows[-1]["step"]) == step and int(rows[0]["step"]) == step - len(rows) + 1
    assert abs(float(rows[-1]["rho_over_rho0"]) * 1000.0 - rho) <= 1e-3 * rho
    assert "omega dt =" in out and (tmp_path / "trace" / "trace.png").stat().st_size > 10_000


def test_trace_of_a_run_that_stays_stable_exits_1_and_names_no_particle(tmp_path):
    proc = subprocess.run([sys.executable, "scripts/trace_particle.py", *TRACE_CASE[:-1], "numerics.t_end=0.004",
                           "--out", tmp_path / "trace"], capture_output=True, text=True, cwd=ROOT, timeout=240)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "without the guard; nothing to trace" in proc.stdout
    assert not (tmp_path / "trace").exists()


def test_trace_cluster_size_counts_a_drop_and_caps_the_bulk():
    sys.path.insert(0, str(ROOT / "scripts"))
    import numpy as np
    import trace_particle as tp

    drop = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [2.0, 1.0]])  # a chain of four, each link 1 apart
    bulk = np.stack(np.meshgrid(np.arange(30.0), np.arange(30.0)), -1).reshape(-1, 2) + 10.0
    x = np.vstack([drop, bulk])
    fluid = np.ones(len(x), bool)
    assert tp.cluster_size(x, fluid, 0, 1.2) == 4
    fluid[1] = False  # a wall particle does not link
    assert tp.cluster_size(x, fluid, 0, 1.2) == 1
    assert tp.cluster_size(x, fluid, len(drop), 1.2, cap=100) == 100


@pytest.mark.parametrize("flow", ["couette", "poiseuille"])
def test_validate_start_up_flow_quick_writes_its_section_and_figures(tmp_path, flow):
    """scripts/validate_couette.py and validate_poiseuille.py share one driver: each writes its own section,
    table and figures, with an error that the series bounds (Couette 0.23 %, Poiseuille 1.63 % at L/dx 20)."""
    doc, images = tmp_path / "validation.md", tmp_path / "images"
    out = run_script(f"scripts/validate_{flow}.py", "--quick", "--quiet", "--doc", doc, "--images", images)
    text = doc.read_text()
    assert f"<!-- {flow}:begin -->" in text and f"python scripts/validate_{flow}.py --quick" in text
    assert f"configs/{flow}.yaml" in text and f"{flow}_series_solution_nondim.csv" in text
    assert (images / f"{flow}_profiles.png").is_file() and (images / f"{flow}_errors.png").is_file()
    row = next(line for line in out.splitlines() if line.startswith("| 20 | 1.5 |"))
    worst = float(row.split("|")[-3].strip().rstrip(" %"))
    assert 0.0 < worst < (1.0 if flow == "couette" else 3.0), row


def test_validate_couette_two_phase_writes_its_section(tmp_path):
    doc, images = tmp_path / "validation.md", tmp_path / "images"
    out = run_script("scripts/validate_couette.py", "--two-phase", "--resolutions", "20", "--quiet", "--doc", doc,
                     "--images", images)
    text = doc.read_text()
    assert "<!-- couette_two_phase:begin -->" in text and "configs/couette_two_phase.yaml" in text
    assert (images / "couette_two_phase_profiles.png").is_file()
    row = next(line for line in out.splitlines() if line.startswith("| 20 |"))
    largest = float(row.split("|")[6].strip().rstrip(" %"))
    assert 0.0 < largest < 1.0, row  # 0.45 % of V0 at L/dx 20


def test_validate_lid_driven_cavity_quick_writes_its_section_and_figure(tmp_path):
    doc, images = tmp_path / "validation.md", tmp_path / "images"
    out = run_script("scripts/validate_lid_driven_cavity.py", "--quick", "--quiet", "--section", "cavity_quick",
                     "--doc", doc, "--images", images)
    text = doc.read_text()
    assert "<!-- cavity_quick:begin -->" in text and "Re = 100" in text and "configs/lid_driven_cavity.yaml" in text
    assert (images / "cavity_quick_profiles.png").is_file()
    row = next(line for line in out.splitlines() if line.startswith("| shipped | 25 |"))
    rms = float(row.split("|")[10])
    assert 0.0 < rms < 0.05, row  # 0.031 U at 25 across to t = 5 s
    proc = subprocess.run([sys.executable, "scripts/validate_lid_driven_cavity.py", "--quick", "--no-doc", "--set",
                           "phases.0.mu=0.002"], capture_output=True, text=True, cwd=ROOT, check=False)
    assert proc.returncode == 2 and "Re = U L / nu = 500" in proc.stderr, proc.stderr


def test_a_quick_validation_leaves_the_shipped_study_alone_and_bad_script_arguments_are_usage_errors(tmp_path):
    """validate_*.py --quick without --doc prints its table and writes neither docs/validation.md nor its
    figures (it would replace the full study with one row); a bad value for a script's list option is exit 2
    with argparse's message, not a traceback, and so is a config or override that does not load, before the
    script starts its runs."""
    doc, images = ROOT / "docs" / "validation.md", ROOT / "docs" / "images" / "poiseuille_profiles.png"
    before = (doc.read_bytes(), images.read_bytes() if images.is_file() else None)
    out = run_script("scripts/validate_poiseuille.py", "--quick", "--quiet")
    assert "--quick: " in out and "keep the full study" in out, out
    assert (doc.read_bytes(), images.read_bytes() if images.is_file() else None) == before
    for moved in (["--doc", tmp_path / "v.md"], ["--images", tmp_path / "images"]):  # one of the two moved only
        out = run_script("scripts/validate_poiseuille.py", "--quick", "--quiet", *moved)
        assert "keep the full study" in out, out
        assert (doc.read_bytes(), images.read_bytes() if images.is_file() else None) == before
    assert not (tmp_path / "v.md").exists() and not (tmp_path / "images").exists()
    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder")
    for script, args in (("benchmark_throughput.py", ["--sizes", "abc"]), ("benchmark.py", ["--jobs", "0"]),
                         ("benchmark_pair_walk.py", ["--sizes", "abc"]), ("gen_config_reference.py", ["--bad"]),
                         ("profile_step.py", ["--set", "foo.bar=1", "--no-doc"]),
                         ("benchmark_half_stencil.py", ["--sizes", "abc"]),
                         # a config that does not load is found before any child process or run starts
                         ("benchmark_walks.py", ["--set", "foo.bar=1", "--no-doc"]),
                         ("benchmark_walks.py", ["--config", "nope.yaml", "--no-doc"]),
                         ("benchmark_against.py", ["--against", ROOT, "--config", "dam_break.yaml", "--set",
                                                   "foo.bar=1", "--no-doc"]),
                         ("stepped_channel_terminal.py", ["--runs", tmp_path / "r", "--variant", "a=foo.bar=1"]),
                         ("stepped_channel_terminal.py", ["--runs", tmp_path / "r", "--config", "nope"]),
                         ("stepped_channel_terminal.py", ["--runs", tmp_path / "r", "--t-end", "-1"]),
                         ("validate_stepped_channel.py", ["--runs", tmp_path / "r", "--set", "foo.bar=1"]),
                         # a count or size that is not positive
                         ("benchmark_throughput.py", ["--steps", "-3", "--no-readme"]),
                         ("validate_couette.py", ["--resolutions", "0", "--no-doc"]),
                         ("stress.py", ["--quick", "--dx", "-0.01"]), ("benchmark_reach.py", ["--rounds", "-2"]),
                         # an output folder that is a file: refused at the start, not after the runs
                         ("benchmark.py", ["--quick", "--out", a_file]), ("stress.py", ["--quick", "--out", a_file]),
                         ("benchmark_checkpoint.py", ["--out", a_file]), ("benchmark_reach.py", ["--out", a_file]),
                         ("validate_dam_break.py", ["--quick", "--images", a_file]),
                         ("validate_dam_break.py", ["--quick", "--doc", tmp_path]),
                         ("validate_two_layer.py", ["--images", a_file]),
                         ("validate_two_phase.py", ["--doc", tmp_path]),
                         ("validate_stepped_channel.py", ["--reuse", "--images", a_file]),
                         ("stress_two_phase.py", ["--quick", "--out", a_file])):
        proc = subprocess.run([sys.executable, f"scripts/{script}", *args], cwd=ROOT, capture_output=True,
                              text=True, timeout=120)
        said = "error:" in proc.stderr or "foo: unknown key" in proc.stderr or "nope.yaml: no such file" in \
            proc.stderr  # argparse's, or the config's
        assert a_file not in args or "is a file, not a folder" in proc.stderr, proc.stderr
        assert tmp_path not in args or "is a folder, not a file" in proc.stderr, proc.stderr
        assert "--t-end" not in args or "argument --t-end: must be above 0" in proc.stderr, proc.stderr
        assert proc.returncode == 2 and "Traceback" not in proc.stderr and said, (script, proc.stderr)
    assert not (tmp_path / "r").exists()  # no run folder made

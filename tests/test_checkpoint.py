"""checkpoint.npz and `python -m sph_taichi resume OUT`: a run that stops and goes on takes the same steps as one
that never stopped, bit for bit; what a resume may not change is refused with exit 2."""
import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from sph_taichi.output.vtk import read_pvd

from conftest import CONFIGS, ROOT, run_cli

DAM = ["--quiet", "--set", "numerics.dx=0.02", "--set", "output.interval=0.01", "--set", "render=null"]
# the stepped channel switches from its open stage to the periodic one at t = 0.006 s, before the split at 0.01 s;
# its probe samples every 2 steps and averages from the start; the air refill runs every 20 steps
CHANNEL = ["--quiet", "--set", "numerics.dx=0.005", "--set", "output.interval=0.005", "--set", "render=null",
           "--set", "boundaries.stages.1.t=0.006", "--set", "probes.0.every=2", "--set", "probes.0.average=[0.0,1.0]"]
SCENES = {
    "dam break": ("dam_break.yaml", DAM, 0.02, 0.04),
    "dam break, verlet": ("dam_break.yaml", DAM + ["--set", "numerics.integrator=verlet",
                                                   "--set", "numerics.link_cell_skin=0.05"], 0.02, 0.04),
    "stepped channel, two stages and a probe": ("stepped_channel_d025.yaml", CHANNEL, 0.01, 0.02),
}


def checkpoint_arrays(folder):
    with np.load(folder / "checkpoint.npz") as z:
        arrays = {k: z[k] for k in z.files}
    return json.loads(arrays.pop("meta").tobytes().decode()), arrays


def diagnostics_rows(folder):
    with open(folder / "diagnostics.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    wall = rows[0].index("wall_s")
    return [[v for i, v in enumerate(r) if i != wall] for r in rows]


def assert_same_state(a, b):
    """Every field of the two checkpoints equal bit for bit (the particle state, the link cells, the counters)."""
    meta_a, fa = checkpoint_arrays(a)
    meta_b, fb = checkpoint_arrays(b)
    assert set(fa) == set(fb)
    differ = [k for k in fa if fa[k].shape != fb[k].shape or not np.array_equal(fa[k], fb[k])]
    assert not differ, differ
    assert meta_a["solver"] == meta_b["solver"] and meta_a["stage_index"] == meta_b["stage_index"]
    return meta_a, meta_b


@pytest.mark.parametrize("scene", list(SCENES))
def test_a_run_that_stops_and_resumes_takes_the_same_steps(tmp_path, scene):
    """A run to t2 against the same run to t1 and then resumed to t2 (with what a crash after the checkpoint
    leaves: a later frame and a later diagnostics row, which the resume drops): the same final state bit for bit,
    the same diagnostics rows, frames and probe files. With a checkpoint that missed a field or a Python-side
    number (the step before's length of verlet, the air added, a probe's sums, the stage's particle set) the
    states part within a few steps."""
    config, extra, t1, t2 = SCENES[scene]
    straight, split = tmp_path / "straight", tmp_path / "split"
    code, _, stderr = run_cli(CONFIGS / config, "--out", straight, *extra, "--set", f"numerics.t_end={t2}")
    assert code == 0, stderr
    code, _, stderr = run_cli(CONFIGS / config, "--out", split, *extra, "--set", f"numerics.t_end={t1}")
    assert code == 0, stderr
    steps1 = json.loads((split / "summary.json").read_text())["steps"]
    (split / "frames" / "frame_00099.vtp").write_text("left by a run killed after its checkpoint")
    with open(split / "diagnostics.csv", "a") as fh:
        fh.write("99999" + ",0" * (len(diagnostics_rows(split)[0])) + "\n")
        fh.write("3")  # a row cut short
    for log in (split / "checkpoint_probes").glob("*.f8"):  # samples the checkpoint does not count
        with open(log, "ab") as fh:
            fh.write(np.full(32 * 6, 7.0).tobytes())
    code, stdout, stderr = run_cli("resume", split, "--set", f"numerics.t_end={t2}", "--quiet")
    assert code == 0, stderr
    meta, _ = assert_same_state(straight, split)
    assert abs(meta["solver"]["t"] - t2) < 1e-12
    assert diagnostics_rows(straight) == diagnostics_rows(split)
    assert [t for t, _ in read_pvd(straight / "series.pvd")] == [t for t, _ in read_pvd(split / "series.pvd")]
    assert sorted(os.listdir(straight / "frames")) == sorted(os.listdir(split / "frames"))
    # drawn again over the whole run, rows before the resume and after it (the same picture as the straight run's)
    assert (straight / "diagnostics.png").read_bytes() == (split / "diagnostics.png").read_bytes()
    if (straight / "probes").is_dir():
        for name in sorted(os.listdir(straight / "probes")):
            if name.endswith(".csv"):
                assert (straight / "probes" / name).read_text() == (split / "probes" / name).read_text(), name
    summary = json.loads((split / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["resumed"] == [{"t": t1, "step": steps1}] and steps1 > 0
    # the rates are the resumed run's own: its loop time over the simulated time since the checkpoint
    assert summary["wall_s_per_simulated_s"] == pytest.approx(summary["loop_s"] / (summary["t"] - t1), rel=1e-12)
    params = json.loads((split / "params.json").read_text())
    assert params["resumes"][0]["overrides"] == [f"numerics.t_end={t2}"]
    assert yaml.safe_load((split / "config.yaml").read_text())["numerics"]["t_end"] == t2


def started_run(out, *args):
    """The dam break run by the real command line into ``out`` in a child process (SIGINT not ignored there, as
    in a background job it would be), once its time loop has written the first checkpoint."""
    proc = subprocess.Popen([sys.executable, "-m", "sph_taichi", str(CONFIGS / "dam_break.yaml"), "--out", str(out),
                             *args], cwd=ROOT, env=dict(os.environ, PYTHONUNBUFFERED="1"), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 300
    while not (out / "checkpoint.npz").is_file() and time.monotonic() < deadline:  # the loop has started
        time.sleep(0.05)
    return proc


def test_ctrl_c_stops_after_a_step_with_a_checkpoint_and_the_run_resumes(tmp_path):
    """SIGINT once the run steps: exit 1, status interrupted, a last frame and a checkpoint at the step it stopped
    after, and a message that says how to go on; the resumed run ends where an uninterrupted one does, bit for
    bit (it has one frame more, the one at the interruption)."""
    args = ["--set", "numerics.dx=0.01", "--set", "output.interval=0.05", "--set", "render=null",
            "--set", "numerics.t_end=0.3"]
    straight, stopped = tmp_path / "straight", tmp_path / "stopped"
    code, _, stderr = run_cli(CONFIGS / "dam_break.yaml", "--out", straight, "--quiet", *args)
    assert code == 0, stderr
    proc = started_run(stopped, "--quiet", *args)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 1, err
    assert "stopping after this step" in err and "interrupted at t =" in err and "Traceback" not in err
    assert f"python -m sph_taichi resume {stopped}" in err
    summary = json.loads((stopped / "summary.json").read_text())
    assert summary["status"] == "interrupted" and 0 < summary["t"] < 0.3 and summary["exit_code"] == 1
    assert "stopped_at_once" not in summary and (stopped / "diagnostics.png").is_file()
    meta, _ = checkpoint_arrays(stopped)
    assert meta["solver"]["t"] == summary["t"] and meta["solver"]["steps"] == summary["steps"]
    assert read_pvd(stopped / "series.pvd")[-1][0] == summary["t"]
    code, _, stderr = run_cli("resume", stopped, "--quiet")
    assert code == 0, stderr
    assert_same_state(straight, stopped)
    # one frame more, the one at the interruption, unless the stop came right after an output (the signal often
    # arrives there: the test sees the first checkpoint when the writer thread, which the outputs wait for, is done)
    times = [t for t, _ in read_pvd(straight / "series.pvd")]
    assert [t for t, _ in read_pvd(stopped / "series.pvd")] == sorted(set(times) | {summary["t"]})



def test_a_second_ctrl_c_stops_at_once_without_the_picture(tmp_path):
    """A second SIGINT sent once the first has been taken (its message read): it stops the run where it is (exit 1,
    status interrupted, said in summary.json's stopped_at_once) with no diagnostics picture drawn after it, whether
    it lands in a step, after the first one's stop has written its frame or while the picture is drawn (on a busy
    machine the two can arrive that far apart). Two sent together may reach the run as one (a signal does not
    queue), so the second waits for the first's message."""
    out = tmp_path / "twice"
    proc = started_run(out, *DAM, "--set", "numerics.t_end=100", "--set", "output.interval=50")
    proc.send_signal(signal.SIGINT)
    lines = []
    for line in proc.stderr:  # --quiet: the stop's message is the first line the run writes
        lines.append(line)
        if "stopping after this step" in line:
            proc.send_signal(signal.SIGINT)
            break
    err = "".join(lines) + proc.communicate(timeout=300)[1]
    assert "stopping after this step" in err and proc.returncode == 1 and "Traceback" not in err, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["exit_code"] == 1, summary
    assert summary["stopped_at_once"] is True and 0 <= summary["t"] < 50, summary  # 0: in the first step
    assert not (out / "diagnostics.png").exists()


def test_a_ctrl_c_after_the_run_while_its_picture_is_drawn_is_in_the_summary(tmp_path):
    """A Ctrl-C that comes after the run's time loop, while the picture is drawn (when the run's own handler is
    gone): the command stops at once (exit 1, "interrupted", no traceback) and summary.json keeps the run's status
    with exit_code 1 and stopped_at_once; it said exit_code 0 or nothing before. The picture raises the
    KeyboardInterrupt here, in the real command line."""
    out = tmp_path / "late"
    code = ("import sys; from sph_taichi import cli\n"
            "def drawn(out): raise KeyboardInterrupt\n"
            "cli.plot_after_run = drawn\n"
            "sys.exit(cli.main(sys.argv[1:]))")
    proc = subprocess.run([sys.executable, "-c", code, str(CONFIGS / "dam_break.yaml"), "--out", str(out), *DAM,
                           "--set", "numerics.t_end=0.01"], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 1 and "interrupted" in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["exit_code"] == 1 and summary["stopped_at_once"] is True, summary


def test_sigterm_stops_after_a_step_with_a_checkpoint(tmp_path):
    """A batch system ends a job with SIGTERM: the run stops as after a Ctrl-C (exit 1, status interrupted, a last
    frame and a checkpoint at the step it stopped after, the resume command), and the message names the signal."""
    out = tmp_path / "terminated"
    proc = started_run(out, "--quiet", *DAM, "--set", "numerics.t_end=100")
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 1, err
    assert "SIGTERM: stopping after this step" in err and "stopped by SIGTERM at t =" in err, err
    assert f"python -m sph_taichi resume {out}" in err and "Traceback" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and 0 < summary["t"] < 100
    meta, _ = checkpoint_arrays(out)
    assert meta["solver"]["t"] == summary["t"] and meta["solver"]["steps"] == summary["steps"]
    assert read_pvd(out / "series.pvd")[-1][0] == summary["t"]


def test_sigterm_before_the_time_loop_leaves_an_interrupted_summary(tmp_path):
    """SIGTERM while Taichi compiles (an empty kernel cache makes that long): exit 1 at once, no traceback, and
    summary.json says interrupted, not "running" as after a plain kill."""
    from sph_taichi.output.lock import FolderLock

    out = tmp_path / "early"
    proc = subprocess.Popen([sys.executable, "-m", "sph_taichi", str(CONFIGS / "dam_break.yaml"), "--out", str(out),
                             "--quiet", *DAM], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, PYTHONUNBUFFERED="1",
                                     TI_OFFLINE_CACHE_FILE_PATH=str(tmp_path / "empty_kernel_cache")))
    deadline = time.monotonic() + 300
    while not (out / "params.json").is_file() and time.monotonic() < deadline:  # the last file before the compile
        time.sleep(0.01)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 1 and "terminated (SIGTERM)" in err and "Traceback" not in err, err
    assert "stopping after this step" not in err  # it had not reached the time loop
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["message"] == "stopped by SIGTERM", summary
    assert summary["exit_code"] == 1 and not (out / "checkpoint.npz").exists()
    FolderLock(out, "after the run").acquire().release()

def test_a_stop_while_the_folder_is_set_up_leaves_a_summary(tmp_path, monkeypatch, capsys):
    """A SIGTERM (or a full disk) after the run has cleared its folder but before its time loop: summary.json says
    interrupted (or error) with the reason, never nothing, which status would report as a run gone without a
    word. Taichi is left out (the signal arrives while params.json is written)."""
    from sph_taichi import cli
    from sph_taichi.output.run_folder import RunFolder

    monkeypatch.setattr(cli, "_start_taichi", lambda scene, params: {"taichi": "-", "light_frontend": False,
                                                                     "arch": "cpu", "threads": 1})
    for raised, code, status, message in ((cli._Terminated(), 1, "interrupted", "stopped by SIGTERM"),
                                          (OSError(28, "No space left on device"), 1, "error",
                                           "OSError: [Errno 28] No space left on device")):
        out = tmp_path / status
        out.mkdir()
        for name in ("summary.json", "params.json", "diagnostics.png"):  # an earlier run's, which the new run clears
            (out / name).write_text('{"status": "ok"}')

        def fails(self, data, raised=raised):
            raise raised

        monkeypatch.setattr(RunFolder, "write_params", fails)
        assert cli.main([str(CONFIGS / "dam_break.yaml"), "--out", str(out), *DAM]) == code
        summary = json.loads((out / "summary.json").read_text())
        assert summary["status"] == status and summary["message"] == message, summary
        assert not (out / "params.json").exists() and not (out / "diagnostics.png").exists()
    assert "terminated (SIGTERM)" in capsys.readouterr().err


def test_an_unstable_run_resumes_from_its_last_good_output(tmp_path):
    """The checkpoint of an unstable run is its last output before the guard fired, so the same run resumed from
    it fails again at the same step on the same particle (test_cli's unstable scene); unstable.vtp is made anew."""
    out = tmp_path / "run"
    args = ["--set", "numerics.c0=0.3", "--set", "numerics.dx=0.01", "--set", "output.interval=0.01"]
    code, _, stderr = run_cli(CONFIGS / "dam_break.yaml", "--out", out, "--quiet", *args)
    assert code == 3, stderr
    first = json.loads((out / "summary.json").read_text())
    meta, _ = checkpoint_arrays(out)
    assert meta["solver"]["t"] <= first["unstable"]["t"] and meta["solver"]["t"] == read_pvd(out / "series.pvd")[-1][0]
    (out / "unstable.vtp").unlink()
    code, _, stderr = run_cli("resume", out, "--quiet")
    assert code == 3, stderr
    assert "its checkpoint is the last output before" in stderr
    again = json.loads((out / "summary.json").read_text())
    assert again["unstable"] == first["unstable"] and again["steps"] == first["steps"]
    assert (out / "unstable.vtp").is_file()


def test_a_resume_may_change_the_output_interval_and_keeps_a_null_ones_own(tmp_path):
    """A changed output.interval: the next output one new interval after the checkpoint; a null interval
    (t_end / 50) stays the run's own as t_end grows."""
    out = tmp_path / "run"
    code, _, stderr = run_cli(CONFIGS / "dam_break.yaml", "--out", out, *DAM, "--set", "numerics.t_end=0.02")
    assert code == 0, stderr
    code, _, stderr = run_cli("resume", out, "--set", "numerics.t_end=0.04", "--set", "output.interval=0.005",
                              "--quiet")
    assert code == 0, stderr
    times = [t for t, _ in read_pvd(out / "series.pvd")]
    assert times == pytest.approx([0.0, 0.01, 0.02, 0.025, 0.03, 0.035, 0.04], abs=1e-12)
    null = tmp_path / "null"
    code, _, stderr = run_cli(CONFIGS / "dam_break.yaml", "--out", null, *DAM, "--set", "numerics.t_end=0.02",
                              "--set", "output.interval=null", "--set", "numerics.max_steps=8")
    assert code == 0, stderr
    assert read_pvd(null / "series.pvd")[1][0] == pytest.approx(0.02 / 50)
    code, _, stderr = run_cli("resume", null, "--set", "numerics.t_end=2.0", "--set", "numerics.max_steps=16",
                              "--quiet")
    assert code == 0, stderr
    steps = np.diff([t for t, _ in read_pvd(null / "series.pvd")])
    assert len(steps) > 3 and steps.max() < 0.02 / 50 * (1 + 1e-9)  # t_end / 50 would be 0.04 s now
    assert yaml.safe_load((null / "config.yaml").read_text())["output"]["interval"] == pytest.approx(0.02 / 50)


def test_a_checkpoint_is_a_copy_that_later_steps_leave_alone(ti32):
    """checkpoint.collect hands its arrays to the writer thread while the run goes on: the fields, the probes'
    sums (which Probe.add adds to in place) and the stage's particle set must not change under it."""
    from sph_taichi import checkpoint
    from sph_taichi.config import load_scene
    from sph_taichi.simulation import Simulation

    scene = load_scene(CONFIGS / "lid_driven_cavity.yaml", ["numerics.dx=0.04", "probes.0.every=1",
                                                            "probes.0.average=null", "numerics.t_end=0.05"])
    sim = Simulation(scene)
    sim.run(progress=False, max_steps=5)
    sim.probes.sample(sim)  # a sample before the checkpoint
    for p in sim.probes.probes:
        p.flushed = len(p.samples)  # as after checkpoint.flush_probe_samples
    arrays = checkpoint.collect(sim, {"out_index": 1, "next_out": 1.0, "interval": 1.0, "entries": []})
    before = {k: v.copy() for k, v in arrays.items()}
    assert any(k.startswith("probe/") for k in arrays)
    for _ in range(3):
        sim.solver.step(1e-3)
        sim.probes.sample(sim)
    changed = [k for k in arrays if not np.array_equal(arrays[k], before[k])]
    assert not changed, changed



def test_the_grouped_copies_give_what_to_numpy_gives_and_put_it_back(ti64):
    """field_copy's kernels against Taichi's own to_numpy and from_numpy, for every kind of field a solver has:
    scalars of several types, vectors, matrices, 0-d fields and struct members, with groups of one and of several
    fields; a copy back in restores each field."""
    import taichi as ti

    from sph_taichi import checkpoint
    from sph_taichi.field_copy import CopyGroup, element_shape, group_key, leaves

    rng = np.random.default_rng(7)
    fields = {"a": ti.field(ti.f64, 37), "b": ti.field(ti.f64, 37), "c": ti.field(ti.i32, 37),
              "d": ti.field(ti.u8, (3, 5)), "v": ti.Vector.field(2, ti.f64, 37), "w": ti.Vector.field(2, ti.f64, 37),
              "m": ti.Matrix.field(2, 3, ti.f32, 4), "col": ti.Matrix.field(3, 1, ti.f64, 37),
              "col2": ti.Matrix.field(3, 1, ti.f64, 37), "zero_d": ti.field(ti.i32, ()),
              "s": ti.Struct.field({"x": ti.f64, "n": ti.types.vector(3, ti.i32), "k": ti.types.matrix(2, 2, ti.f64)},
                                   shape=())}
    for f in list(fields.values())[:-1]:
        f.from_numpy(rng.integers(0, 200, f.shape + element_shape(f)).astype(f.to_numpy().dtype))
    fields["s"].from_numpy({"x": np.array(2.5), "n": np.array([1, -2, 3], np.int32),
                            "k": np.array([[1.0, 2.0], [3.0, 4.0]])})

    class Holder:  # what checkpoint.solver_fields walks
        pass

    holder = Holder()
    vars(holder).update(fields)
    by: dict = {}
    for name, f in leaves(checkpoint.solver_fields(holder)):
        by.setdefault(group_key(f), []).append((name, f))
    groups = [CopyGroup([n for n, _ in it], [f for _, f in it], *key) for key, it in by.items()]
    assert max(len(g.names) for g in groups) >= 2 and len(groups) < len(leaves(checkpoint.solver_fields(holder)))
    got = {k: v for g in groups for k, v in g.copy_out().items()}
    want = {}
    for name, f in fields.items():
        data = f.to_numpy()
        want.update({f"field/{name}/{k}": v for k, v in data.items()} if isinstance(data, dict)
                    else {f"field/{name}": data})
    assert set(got) == set(want)
    for k in want:
        assert got[k].dtype == want[k].dtype and got[k].shape == want[k].shape and np.array_equal(got[k], want[k]), k
    saved = {k: v.copy() for k, v in got.items()}
    for f in list(fields.values())[:-1]:
        f.fill(0)
    fields["s"].from_numpy({"x": np.array(0.0), "n": np.zeros(3, np.int32), "k": np.zeros((2, 2))})
    for g in groups:
        g.copy_in(saved)
    again = {k: v for g in groups for k, v in g.copy_out().items()}
    assert all(np.array_equal(again[k], saved[k]) for k in saved)
    assert fields["v"].to_numpy().tolist() == saved["field/v"].tolist()  # Taichi's own reading agrees

@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("ckpt") / "run"
    code, _, stderr = run_cli(CONFIGS / "dam_break.yaml", "--out", out, *DAM, "--set", "numerics.t_end=0.01")
    assert code == 0, stderr
    return out


@pytest.mark.parametrize("setting, text", [
    ("numerics.dx=0.01", "a resume can change only numerics.t_end"),
    ("numerics.artificial_viscosity=0.1", "a resume can change only numerics.t_end"),
    ("numerics.t_end=0.005", "the run is at t = 0.01 s already"),
    ("numerics.cfl=2", "numerics.cfl"),
])
def test_a_resume_refuses_what_it_cannot_change(finished, setting, text):
    code, _, stderr = run_cli("resume", finished, "--set", setting, "--quiet")
    assert code == 2 and "Traceback" not in stderr
    assert text in stderr, stderr
    assert json.loads((finished / "summary.json").read_text())["status"] == "ok"  # the folder is left as it was


def test_a_resume_refuses_an_edited_config_and_a_folder_without_checkpoint(finished, tmp_path):
    code, _, stderr = run_cli("resume", finished, "--quiet")
    assert code == 2 and "the run is at t = 0.01 s already" in stderr and "--set numerics.t_end" in stderr
    code, _, stderr = run_cli("resume", finished, "--set", "numerics.t_end=0.02", "--set", "numerics.max_steps=2",
                              "--quiet")
    assert code == 2 and "numerics.max_steps: the run has taken" in stderr and "(got 2)" in stderr, stderr
    edited = tmp_path / "edited"
    edited.mkdir()
    for name in ("config.yaml", "checkpoint.npz", "params.json", "summary.json"):
        (edited / name).write_bytes((finished / name).read_bytes())
    config = yaml.safe_load((edited / "config.yaml").read_text())
    config["numerics"]["cfl"], config["numerics"]["c0_factor"] = 0.3, 12.0
    (edited / "config.yaml").write_text(yaml.safe_dump(config))
    code, _, stderr = run_cli("resume", edited, "--set", "numerics.t_end=0.02", "--quiet")
    assert code == 2 and "numerics.c0_factor is 12.0 here and 10.0 in the checkpoint" in stderr, stderr
    assert "numerics.cfl is" not in stderr  # a resume may change the CFL number
    config = yaml.safe_load((finished / "config.yaml").read_text())
    config["phases"][0]["rho0"] = 998.0  # an item of a list: named by its dotted key, not the whole list
    (edited / "config.yaml").write_text(yaml.safe_dump(config))
    code, _, stderr = run_cli("resume", edited, "--set", "numerics.t_end=0.02", "--quiet")
    assert code == 2 and "phases.0.rho0 is 998.0 here and 1000.0 in the checkpoint" in stderr, stderr
    (edited / "config.yaml").write_bytes((finished / "config.yaml").read_bytes())
    (edited / "checkpoint.npz").write_text("not an archive")
    code, _, stderr = run_cli("resume", edited, "--set", "numerics.t_end=0.02", "--quiet")
    assert code == 2 and "is not a readable checkpoint (not an .npz archive)" in stderr, stderr
    with np.load(finished / "checkpoint.npz") as z:  # one written by a build with other fields
        np.savez(edited / "checkpoint.npz", **{k: z[k] for k in z.files if k != "field/state.rho"})
    code, _, stderr = run_cli("resume", edited, "--set", "numerics.t_end=0.02", "--quiet")
    assert code == 2 and "fields do not match this build (missing ['state.rho']" in stderr, stderr
    assert json.loads((edited / "summary.json").read_text())["status"] == "ok"  # built before the folder is touched
    (edited / "config.yaml").write_text("numerics: [1, 2\n")
    code, _, stderr = run_cli("resume", edited, "--set", "numerics.t_end=0.02", "--quiet")
    assert code == 2 and "not valid YAML" in stderr and "Traceback" not in stderr, stderr
    (edited / "config.yaml").write_bytes((finished / "config.yaml").read_bytes())
    (edited / "checkpoint.npz").write_bytes((finished / "checkpoint.npz").read_bytes())
    (edited / "diagnostics.csv").write_text("t,dt\n0,0\n")  # not this run's
    code, _, stderr = run_cli("resume", edited, "--set", "numerics.t_end=0.02", "--quiet")
    assert code == 2 and "no step column" in stderr and "Traceback" not in stderr, stderr
    assert json.loads((edited / "summary.json").read_text())["status"] == "ok"  # the folder's own summary again
    (edited / "checkpoint.npz").write_bytes(b"not a checkpoint")
    code, _, stderr = run_cli("resume", edited, "--set", "numerics.t_end=0.02", "--quiet")
    assert code == 2 and "not a readable checkpoint" in stderr and "Traceback" not in stderr
    none = tmp_path / "none"
    code, _, stderr = run_cli(CONFIGS / "dam_break.yaml", "--out", none, *DAM, "--set", "numerics.t_end=0.01",
                              "--set", "output.checkpoint=false")
    assert code == 0 and not (none / "checkpoint.npz").exists()
    code, _, stderr = run_cli("resume", none, "--set", "numerics.t_end=0.02", "--quiet")
    assert code == 2 and "no checkpoint.npz" in stderr
    code, _, stderr = run_cli("resume", tmp_path / "nothing_here", "--quiet")
    assert code == 2 and "not a run folder" in stderr


def test_a_new_run_in_the_folder_removes_the_old_checkpoint(finished, tmp_path):
    out = tmp_path / "run"
    for name in ("config.yaml", "checkpoint.npz"):
        out.mkdir(exist_ok=True)
        (out / name).write_bytes((finished / name).read_bytes())
    code, _, stderr = run_cli(CONFIGS / "dam_break.yaml", "--out", out, *DAM, "--set", "numerics.max_steps=1",
                              "--set", "output.checkpoint=false")
    assert code == 0, stderr
    assert not (out / "checkpoint.npz").exists()


def _snapshot(folder):
    return {p.relative_to(folder): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_a_folder_in_use_is_refused_and_left_alone(finished, tmp_path):
    """While one process holds a run folder, a resume of it and a new run into it exit 2 naming the holder and
    change nothing there; the lock goes with its process, also after a kill -9; a running run holds its folder.
    `status` tells a running run (its process, how far) from a killed one (with the resume command) and a
    finished one."""
    from sph_taichi.config.loader import ConfigError
    from sph_taichi.output.lock import FolderLock

    busy = tmp_path / "busy"
    busy.mkdir()
    for name in ("config.yaml", "checkpoint.npz", "params.json", "summary.json", "diagnostics.csv"):
        (busy / name).write_bytes((finished / name).read_bytes())
    holder = subprocess.Popen([sys.executable, "-c", "import sys; from sph_taichi.output.lock import FolderLock; "
                               f"held = FolderLock({str(busy)!r}, 'the holder of this test').acquire(); "
                               "print('held', flush=True); sys.stdin.read()"],
                              cwd=ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        before = _snapshot(busy)
        for args in (("resume", busy, "--set", "numerics.t_end=0.02", "--quiet"),
                     (CONFIGS / "dam_break.yaml", "--out", busy, *DAM, "--set", "numerics.max_steps=1")):
            code, _, stderr = run_cli(*args)
            assert code == 2 and "Traceback" not in stderr, stderr
            assert f"{busy}: in use by another run (the holder of this test, process {holder.pid} on " in stderr
        assert _snapshot(busy) == before
    finally:
        holder.kill()
        holder.wait(timeout=60)
    FolderLock(busy, "after the kill").acquire().release()  # the operating system dropped the holder's lock

    running = tmp_path / "running"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "sph_taichi", str(CONFIGS / "dam_break.yaml"), "--out",
                             str(running), *DAM, "--set", "numerics.t_end=100"], cwd=ROOT, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 300
        while not (running / "checkpoint.npz").is_file() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert proc.poll() is None
        with pytest.raises(ConfigError, match=f"in use by another run \\(python -m sph_taichi .*dam_break.yaml, "
                                              f"process {proc.pid} on "):
            FolderLock(running, "this test").acquire()
        code, stdout, stderr = run_cli("status", running)  # what status says of it: running, how far
        assert code == 0, stderr
        assert f"{running}: running (python -m sph_taichi " in stdout and f"process {proc.pid} on " in stdout
        assert " s of 100 s (" in stdout and "resume" not in stdout, stdout
        assert f"  its history so far: python -m sph_taichi plot {running}\n" in stdout, stdout
        code, stdout, stderr = run_cli("plot", running)  # its diagnostics so far, as a preview beside the run's own
        assert code == 0, stderr
        assert stdout.startswith(f"{running / 'diagnostics_preview.png'} (the rows written so far; the run is still "
                                 f"going: python -m sph_taichi ") and f"process {proc.pid} on " in stdout, stdout
        assert (running / "diagnostics_preview.png").read_bytes()[:4] == b"\x89PNG"
        assert not (running / "diagnostics.png").exists()
    finally:
        proc.kill()
        proc.wait(timeout=60)
    code, stdout, _ = run_cli("status", running)  # killed: the summary still says running, no process holds it
    assert code == 0 and f"{running}: gone: summary.json says running, but no process holds the folder" in stdout
    assert f"go on with python -m sph_taichi resume {running}\n" in stdout, stdout
    code, stdout, _ = run_cli("plot", running)  # its picture says so too
    assert code == 0 and stdout == f"{running / 'diagnostics.png'} (summary.json says running, but no process " \
                                   f"holds the folder: killed?)\n", stdout
    code, stdout, _ = run_cli("status", finished)
    assert code == 0 and stdout.startswith(f"{finished}: ok: t = 0.01 s in ") and "--set numerics.t_end=" in stdout
    code, _, stderr = run_cli("status", tmp_path / "nothing")
    assert code == 2 and "not a run folder" in stderr and "Traceback" not in stderr


def test_a_file_system_without_locks_warns_and_runs_unlocked(tmp_path, monkeypatch):
    """flock failing for another reason than a holder (ENOLCK on some NFS mounts) is a warning, not a refusal
    naming a holder that does not exist; a held lock with an empty file (its holder had not written yet) is still
    refused."""
    import errno
    import fcntl

    from sph_taichi.config.loader import ConfigError
    from sph_taichi.output import lock

    def no_locks(fd, op):
        raise OSError(errno.ENOLCK, "No locks available")

    monkeypatch.setattr(lock.fcntl, "flock", no_locks)
    with pytest.warns(UserWarning, match="cannot lock the run folder .*No locks available"):
        held = lock.FolderLock(tmp_path / "nfs", "this test").acquire()
    held.release()
    monkeypatch.undo()
    (tmp_path / "fresh").mkdir()
    with open(tmp_path / "fresh" / lock.NAME, "w") as fh:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        with pytest.raises(ConfigError, match="in use by another run \\(a process that has not said which yet\\)"):
            lock.FolderLock(tmp_path / "fresh", "this test").acquire()


def test_status_of_a_run_before_its_first_output_and_of_odd_folders(finished, tmp_path, capsys):
    """status while the run still compiles (no diagnostics row yet), of a folder with a truncated checkpoint, and a
    run whose --out is a file: a clear line each, no traceback."""
    from sph_taichi.cli import main
    from sph_taichi.output.lock import FolderLock

    early = tmp_path / "early"
    early.mkdir()
    (early / "config.yaml").write_bytes((finished / "config.yaml").read_bytes())
    (early / "summary.json").write_text('{"status": "running"}')
    with FolderLock(early, "a run still compiling"):
        assert main(["status", str(early)]) == 0
    out = capsys.readouterr().out
    assert f"{early}: running (a run still compiling, process {os.getpid()} on " in out
    assert "at its last output: no output yet" in out and "resume" not in out
    (early / "checkpoint.npz").write_bytes((finished / "checkpoint.npz").read_bytes()[:1000])
    assert main(["status", str(early)]) == 0
    out = capsys.readouterr().out
    assert f"{early}: gone: summary.json says running" in out and "checkpoint at" not in out
    code, _, stderr = run_cli("resume", early, "--set", "numerics.t_end=0.02", "--quiet")
    assert code == 2 and "not a readable checkpoint" in stderr and "Traceback" not in stderr
    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder")
    code, _, stderr = run_cli(CONFIGS / "dam_break.yaml", "--out", a_file, *DAM)
    assert code == 2 and f"{a_file}: cannot be the run folder" in stderr and "Traceback" not in stderr, stderr
    stopped = tmp_path / "stopped"  # a run stopped by Ctrl-C ended, it did not finish
    shutil.copytree(finished, stopped)
    summary = json.loads((stopped / "summary.json").read_text())
    assert summary["finished"]
    (stopped / "summary.json").write_text(json.dumps({**summary, "status": "interrupted"}))
    assert main(["status", str(stopped)]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"{stopped}: interrupted: t = 0.01 s in ") and f"(ended {summary['finished']})" in out, out
    assert main(["status", str(finished)]) == 0
    assert f"(finished {summary['finished']})" in capsys.readouterr().out
    # a run whose time went NaN: summary.json and params.json keep the non-finite numbers as text
    (stopped / "summary.json").write_text(json.dumps({**summary, "status": "unstable", "t": "nan"}))
    params = json.loads((stopped / "params.json").read_text())
    (stopped / "params.json").write_text(json.dumps({**params, "u_ref": "nan"}))
    assert main(["status", str(stopped)]) == 0
    assert capsys.readouterr().out.startswith(f"{stopped}: unstable: t = nan s in ")
    assert main(["status", "--json", str(stopped)]) == 0

    def refuse(constant):
        raise ValueError(f"{constant} is not JSON")
    assert json.loads(capsys.readouterr().out, parse_constant=refuse)["summary_t"] == "nan"  # strict JSON
    assert main(["plot", str(stopped)]) == 0
    captured = capsys.readouterr()
    assert "not drawn" not in captured.err and (stopped / "diagnostics.png").is_file(), captured.err


def test_the_commands_a_message_names_can_be_pasted_into_a_shell(finished, tmp_path, capsys):
    """A run folder whose name has a space and a quote: status's resume hint quotes it, so that pasting the line
    into a shell names the folder and not two words."""
    import shlex

    from sph_taichi.cli import main

    odd = tmp_path / "dam break's run"
    shutil.copytree(finished, odd)
    assert main(["status", str(odd)]) == 0
    out = capsys.readouterr().out
    hint = out.split("go on with ")[1].splitlines()[0]
    words = shlex.split(hint)
    assert words[:4] == ["python", "-m", "sph_taichi", "resume"] and words[4] == str(odd), hint


def test_a_stop_while_a_resume_sets_up_its_folder_leaves_a_summary(finished, tmp_path, monkeypatch):
    """A resume writes "running" before it trims its folder to the checkpoint: a SIGTERM during the trim or while
    config and params are written leaves "interrupted" with the time it resumed at, never "running"; a folder the
    trim refuses (ConfigError, before anything changed) gets its own summary back. Taichi and the solver are left
    out (the stop comes before the time loop)."""

    from sph_taichi import cli, simulation
    from sph_taichi.config.loader import ConfigError
    from sph_taichi.output.run_folder import RunFolder

    monkeypatch.setattr(cli, "_start_taichi", lambda scene, params: {"taichi": "-", "light_frontend": False,
                                                                     "arch": "cpu", "threads": 1})
    monkeypatch.setattr(simulation.Simulation, "from_checkpoint", staticmethod(lambda *a, **k: object()))
    own_init = RunFolder.__init__

    def trims_then(raised):
        def init(self, *a, **k):
            own_init(self, *a, **k)
            raise raised
        return init

    def fails_with(raised):
        def fail(self, *a, **k):
            raise raised
        return fail

    for label, patch, code, status in (("trim", ("__init__", trims_then(cli._Terminated())), 1, "interrupted"),
                                       ("params", ("write_params", fails_with(cli._Terminated())), 1, "interrupted"),
                                       ("refused", ("__init__", fails_with(ConfigError(["refused here"]))), 2, "ok")):
        out = tmp_path / label
        shutil.copytree(finished, out)
        before = (out / "summary.json").read_text()
        with monkeypatch.context() as m:
            m.setattr(RunFolder, *patch)
            assert cli.main(["resume", str(out), "--set", "numerics.t_end=0.02", "--quiet"]) == code, label
        summary = json.loads((out / "summary.json").read_text())
        assert summary["status"] == status, (label, summary)
        if status == "interrupted":
            assert summary["message"] == "stopped by SIGTERM" and summary["resumed_at"]["t"] == pytest.approx(0.01)
        else:
            assert (out / "summary.json").read_text() == before

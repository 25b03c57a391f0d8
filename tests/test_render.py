"""Offscreen rendering: a tiny run ends as an mp4 (render section) and renders to a gif through the
real command line; stills of known particle layouts put their colours where the particles are, at
their size in metres; bad input exits 2 naming the option; a machine without OpenGL gets told
what to install."""
import ctypes.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from sph_taichi.cli import main
from sph_taichi.output import render
from sph_taichi.output.derived import neighbour_pairs, vorticity
from sph_taichi.output.render import WATER
from sph_taichi.output.vtk import read_pvd, write_pvd, write_vtp

from conftest import CONFIGS, ROOT, run_cli

TINY = ["--set", "numerics.dx=0.012", "--set", "numerics.t_end=0.05", "--set", "output.interval=0.01"]


def water_mask(img: np.ndarray, tol: int = 40) -> np.ndarray:
    return np.all(np.abs(img[..., :3].astype(int) - np.array(WATER)) <= tol, axis=-1)


def background_mask(img: np.ndarray) -> np.ndarray:
    return np.all(img[..., :3] >= 240, axis=-1)


def read_mp4(path):
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    w, h = meta["size"]
    return [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in reader]


def read_gif(path):
    import imageio.v3 as iio

    return iio.imread(path, index=None)


def read_png(path):
    import imageio.v3 as iio

    return iio.imread(path)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """The dam break at dx = 0.012 to t = 0.05 s (6 frames) with a render section: an mp4 at the end."""
    out = tmp_path_factory.mktemp("render") / "run"
    code, _, stderr = run_cli(CONFIGS / "dam_break.yaml", "--out", out, "--quiet", *TINY,
                              "--set", "render.size=[320,240]", "--set", "render.fps=10")
    assert code == 0, stderr
    return out


def check_movie(frames, n, size):
    w, h = size
    assert len(frames) == n
    for img in frames:
        assert img.shape[:2] == (h, w)
        assert water_mask(img).sum() > 50, "no water-blue pixels"
        assert background_mask(img).mean() > 0.3, "no background"
    # at t = 0 the column fills the left quarter of the tank: all water pixels in the left half
    first = water_mask(frames[0])
    assert first[:, : w // 2].sum() > 0.95 * first.sum()


def test_run_with_render_section_ends_as_mp4(tiny_run):
    n = len(read_pvd(tiny_run / "series.pvd"))
    assert n == 6
    check_movie(read_mp4(tiny_run / "animation.mp4"), n, (320, 240))
    assert not list(tiny_run.glob("*.part*"))


def test_render_command_writes_gif_and_stills(tiny_run):
    code, stdout, stderr = run_cli("render", tiny_run, "--output", "movie.gif", "--size", "240x160", "--fps", "5")
    assert code == 0, stderr
    assert "Traceback" not in stderr and "bad X server" not in stderr
    assert "movie.gif" in stdout and "still going" not in stderr
    assert "%|" not in stderr  # stderr is a pipe here, as in a batch job's log: no bar redrawn with carriage returns
    check_movie(read_gif(tiny_run / "movie.gif"), len(read_pvd(tiny_run / "series.pvd")), (240, 160))
    from sph_taichi.output.lock import FolderLock

    with FolderLock(tiny_run, "a run of this test"):  # a preview of a run still going: said, and rendered
        code, stdout, stderr = run_cli("render", tiny_run, "--frames", "0.02,0.05", "--field", "speed", "--quiet")
    assert code == 0, stderr
    assert f"{tiny_run}: a run is still going there (a run of this test, process {os.getpid()} on " in stderr
    for name in ("still_t0.020.png", "still_t0.050.png"):
        img = read_png(tiny_run / name)
        assert img.shape[:2] == (240, 320)  # the size of the config's render section
        assert background_mask(img).mean() > 0.3 and not background_mask(img).all()


def test_unstable_run_still_renders_the_frames_it_kept(tmp_path):
    """The blow-up of test_cli: exit 3 stays, and the movie shows the frames before it; of the
    stills asked for, the one the frames reach is written and the later one is left out."""
    out = tmp_path / "run"
    code, _, stderr = run_cli(CONFIGS / "dam_break.yaml", "--out", out, "--quiet", "--set", "numerics.c0=0.3",
                              "--set", "numerics.dx=0.01", "--set", "output.interval=0.01",
                              "--set", "render={output: movie.gif, size: [160, 120], stills: [0.0, 9.0]}")
    assert code == 3, stderr
    frames = read_gif(out / "movie.gif")
    assert len(frames) == len(read_pvd(out / "series.pvd")) and frames.shape[1:3] == (120, 160)
    assert (out / "still_t0.000.png").is_file()
    assert not list(out.glob("still_t9*")) and "no frame near t = 9 s" in stderr and "left out" in stderr


# --------------------------------------------------------------------------- known layouts
def synthetic_run(folder, points, *, velocity=None, dx=0.02, times=(0.0,), arrays=("velocity", "phase", "kind")):
    """A run folder of frames that all hold ``points`` (2D), in the unit square, one water phase."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "frames").mkdir(exist_ok=True)
    n = len(points)
    p3 = np.zeros((n, 3), np.float32)
    p3[:, :2] = points
    v = np.zeros((n, 3), np.float32)
    if velocity is not None:
        v[:, :2] = velocity
    data = {"velocity": v, "phase": np.zeros(n, np.int32), "kind": np.zeros(n, np.int32),
            "density": np.full(n, 1000.0, np.float32), "mass": np.full(n, 1000.0 * dx * dx, np.float32)}
    entries = []
    for i, t in enumerate(times):
        name = f"frames/frame_{i:05d}.vtp"
        write_vtp(folder / name, p3, {k: data[k] for k in arrays})
        entries.append((t, name))
    write_pvd(folder / "series.pvd", entries)
    config = {"dim": 2, "domain": {"min": [0.0, 0.0], "max": [1.0, 1.0]}, "gravity": [0.0, -9.81],
              "phases": [{"name": "water", "rho0": 1000.0}], "numerics": {"dx": dx}}
    (folder / "config.yaml").write_text(yaml.safe_dump(config))
    return folder


def left_block(dx=0.02):
    g = (np.arange(round(0.5 / dx)) + 0.5) * dx
    h = (np.arange(round(1.0 / dx)) + 0.5) * dx
    x, y = np.meshgrid(g, h, indexing="ij")
    return np.stack([x.ravel(), y.ravel()], axis=1)


def test_still_puts_water_where_the_particles_are_at_their_size(tmp_path, capsys):
    """Water fills x < 0.5 of the unit square (spacing 0.05 m). The view is the square plus a 3 %
    margin, so at 400 x 400 pixels the block's right edge is column 200. Discs of diameter dx on a
    lattice of spacing dx cover pi/4 of the block (a little less once rasterised); discs of dx/2 a
    quarter of that."""
    dx = 0.05
    run = synthetic_run(tmp_path / "run", left_block(dx), dx=dx)
    coverage = {}
    for diameter in (dx, dx / 2):
        assert main(["render", str(run), "--stills", "0", "--size", "400x400", "--no-time", "--no-colorbar",
                     "--point-size", str(diameter), "--quiet"]) == 0, capsys.readouterr().err
        img = read_png(run / "still_t0.000.png")
        assert img.shape[:2] == (400, 400)
        blue = water_mask(img, tol=10)
        ppm = 400 / 1.06
        lo, hi = int(0.03 * ppm) + 2, int(0.53 * ppm) - 2  # inside the block, 2 pixels from its edges
        assert blue[:, 203:].sum() == 0, "water pixels right of the block"
        assert background_mask(img[:, 203:]).all()
        coverage[diameter] = blue[lo:400 - lo, lo:hi].mean()
    assert 0.6 < coverage[dx] < 0.9
    assert 2.5 < coverage[dx] / coverage[dx / 2] < 5.5


def test_a_zoomed_view_draws_only_the_particles_in_it(tmp_path, capsys):
    """A view box [0, 0.3] x [0, 0.5] of the water block x < 0.5 (spacing 0.02 m) at 400 x 400: the box's height
    sets the scale (with the 3 % margin, 400 / 0.53 pixels per metre) and its centre x = 0.15 m the middle
    column, so its right edge plus half a disc is column 200 + 0.16 * 400 / 0.53; the water beyond it, which
    would lie under the colour bar's strip, is not drawn."""
    dx = 0.02
    run = synthetic_run(tmp_path / "run", left_block(dx), dx=dx)
    assert main(["render", str(run), "--stills", "0", "--size", "400x400", "--no-time", "--no-colorbar",
                 "--set", "view=[[0, 0], [0.3, 0.5]]", "--quiet"]) == 0, capsys.readouterr().err
    blue = water_mask(read_png(run / "still_t0.000.png"), tol=10)
    edge = int(200 + 0.16 * 400 / 0.53)
    assert blue[:, edge + 3:].sum() == 0 and blue[:, edge - 40:edge - 3].mean() > 0.4


def test_scalar_field_uses_the_given_fixed_range(tmp_path, capsys):
    """Speed 1 m/s in a range [0, 1] is the top of viridis (yellow); no phase blue is drawn."""
    pts = left_block()
    run = synthetic_run(tmp_path / "run", pts, velocity=np.tile([0.6, 0.8], (len(pts), 1)))
    assert main(["render", str(run), "--stills", "0", "--size", "200x200", "--field", "speed", "--range", "0,1",
                 "--quiet"]) == 0, capsys.readouterr().err
    img = read_png(run / "still_t0.000.png").astype(int)
    yellow = np.all(np.abs(img[..., :3] - [253, 231, 37]) <= 12, axis=-1)
    assert yellow[:, :100].sum() > 1000
    assert water_mask(img, tol=10).sum() == 0


def test_vorticity_of_a_solid_body_rotation_is_twice_the_rate():
    rng = np.random.default_rng(1)
    dx = 0.02
    x = left_block(dx) + rng.normal(0.0, 0.05 * dx, (1250, 2))
    omega = 3.0
    v = omega * np.stack([-(x[:, 1] - 0.5), x[:, 0] - 0.25], axis=1)
    w = vorticity(x, v, np.full(len(x), dx * dx), 1.3 * dx)
    np.testing.assert_allclose(w, 2 * omega, rtol=0, atol=1e-9)  # also at the block's edges (corrected gradient)
    a, b = neighbour_pairs(x, 2.6 * dx)
    d = np.linalg.norm(x[:, None] - x[None], axis=2)
    assert len(a) == int((d < 2.6 * dx).sum()) - len(x)
    assert np.all(d[a, b] < 2.6 * dx)


# --------------------------------------------------------------------------- bad input
BAD = [
    (["--field", "foo"], "--field", "foo"),
    (["--field", "pressure"], "--field", "no 'pressure' array"),
    (["--range", "abc"], "--range", "abc"),
    (["--range", "2,1"], "--range", "[2.0, 1.0]"),
    (["--size", "800"], "--size", "800"),
    (["--size", "321x240"], "--size", "321x240"),
    (["--size", "4x4"], "--size", "4x4"),
    (["--fps", "0"], "--fps", "0"),
    (["--output", "movie.avi"], "--output", "movie.avi"),
    (["--cmap", "nocolours"], "--cmap", "nocolours"),
    (["--stills", "0.5"], "--stills", "0.5"),
    (["--set", "zoom=2"], "--set zoom", "unknown render key"),
]


@pytest.mark.parametrize("args,option,text", BAD, ids=[f"{b[1]}:{b[2]}" for b in BAD])
def test_bad_options_exit_2_naming_the_option(tmp_path, capsys, args, option, text):
    run = synthetic_run(tmp_path / "run", left_block(), arrays=("velocity", "phase", "kind"))
    assert main(["render", str(run), "--quiet", *args]) == 2
    err = capsys.readouterr().err
    assert option in err and text in err, err
    assert "Traceback" not in err
    assert not list(run.glob("*.mp4")) and not list(run.glob("*.png"))


def test_bad_folders_exit_2(tmp_path):
    code, _, stderr = run_cli("render", tmp_path / "missing")
    assert code == 2 and "no such run folder" in stderr and "Traceback" not in stderr
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "config.yaml").write_text(yaml.safe_dump({"dim": 2}))
    code, _, stderr = run_cli("render", empty)
    assert code == 2 and "no frames to render" in stderr and str(empty) in stderr
    code, _, stderr = run_cli("render", tmp_path)
    assert code == 2 and "no config.yaml" in stderr


@pytest.mark.skipif(ctypes.util.find_library("OSMesa") is not None, reason="OSMesa is installed here")
def test_missing_offscreen_opengl_says_what_to_install(tmp_path, capsys, monkeypatch):
    """VTK told to use OSMesa on a machine without libOSMesa: the probe fails (in a child process,
    the crash does not reach us) and the message names the packages and xvfb-run; exit 1."""
    run = synthetic_run(tmp_path / "run", left_block())
    monkeypatch.setenv(render.GL_VAR, render.GL_OSMESA)
    monkeypatch.setattr(render, "_gl_window", None)
    assert main(["render", str(run), "--stills", "0", "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "no usable offscreen OpenGL" in err and "libosmesa6" in err and "xvfb-run" in err
    assert not (run / "still_t0.000.png").exists()


@pytest.mark.skipif(ctypes.util.find_library("OSMesa") is not None,
                    reason="the test makes the render fail by asking VTK for OSMesa, which is installed here and "
                           "would draw")
def test_a_render_that_fails_after_the_run_is_exit_1_in_summary_json_too(tmp_path, monkeypatch):
    """The run ends ok and its render section cannot draw (VTK told to use OSMesa, which is not here): exit 1,
    and summary.json keeps the run's status ok beside the exit code 1 of the command."""
    monkeypatch.setenv(render.GL_VAR, render.GL_OSMESA)  # run_cli's child inherits it
    out = tmp_path / "run"
    code, _, stderr = run_cli(CONFIGS / "dam_break.yaml", "--out", out, "--quiet", *TINY, "--set",
                              "numerics.t_end=0.02", "--set", "render.size=[160,120]")
    assert code == 1 and "rendering failed; the run's results" in stderr and "Traceback" not in stderr, stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["exit_code"] == 1, summary


def test_the_end_of_a_run_takes_a_removed_preview_off_the_list_of_renders(tmp_path):
    """remove_previews deletes animation_preview.* and drops it from rendered.txt, keeping the other movies."""
    from sph_taichi.output.run_folder import RENDERED, remove_previews

    (tmp_path / "animation_preview.mp4").write_bytes(b"partial")
    (tmp_path / RENDERED).write_text("clips/dam.gif\nanimation_preview.mp4\nmovie.gif\n")
    remove_previews(tmp_path)
    assert not (tmp_path / "animation_preview.mp4").exists()
    assert (tmp_path / RENDERED).read_text() == "clips/dam.gif\nmovie.gif\n"


def test_solver_package_imports_without_pyvista():
    code = ("import sys; sys.modules['pyvista'] = sys.modules['imageio'] = sys.modules['PIL'] = None; "
            "sys.modules['matplotlib'] = None; "
            "import sph_taichi.cli, sph_taichi.output.render, sph_taichi.output.run_folder, sph_taichi.output.plot, "
            "sph_taichi.probes")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr


def test_a_preview_movie_is_named_so_and_a_short_run_renders_what_its_frames_reach(tmp_path):
    """render while a run holds the folder writes animation_preview.mp4, never the final name, and the run's end
    removes it; a resume removes the movies render wrote in the folder under other names, not those outside;
    render of a run shorter than its config's stills leaves those stills out with a note (exit 0), while a still
    asked for on the command line that no frame reaches is an error (exit 2)."""
    from sph_taichi.output.lock import FolderLock

    out = tmp_path / "run"
    run = ["--quiet", *TINY, "--set", "render.size=[160,120]", "--set", "render.stills=[0.02,9.0]"]
    code, _, stderr = run_cli(CONFIGS / "dam_break.yaml", "--out", out, *run, "--set", "render.enabled=false")
    assert code == 0, stderr
    with FolderLock(out, "a run of this test"):
        code, _, stderr = run_cli("render", out, "--quiet")
    assert code == 0, stderr
    assert "no frame near t = 9 s" in stderr and "left out" in stderr, stderr
    assert (out / "animation_preview.mp4").is_file() and not (out / "animation.mp4").exists()
    code, _, stderr = run_cli("render", out, "--stills", "9", "--quiet")
    assert code == 2 and "no frame near t = 9 s" in stderr, stderr
    summary = json.loads((out / "summary.json").read_text())
    (out / "summary.json").write_text(json.dumps({**summary, "status": "interrupted"}))
    code, _, stderr = run_cli("render", out, "--stills", "0.02", "--quiet")
    assert code == 0 and "the run did not end ok (interrupted)" in stderr, stderr
    for movie in ("clips/dam.gif", tmp_path / "outside.gif"):  # movies under names of their own, in and out
        code, _, stderr = run_cli("render", out, "--output", movie, "--size", "80x60", "--quiet")
        assert code == 0, stderr
    assert (out / "clips" / "dam.gif").is_file() and (tmp_path / "outside.gif").is_file()
    code, _, stderr = run_cli("resume", out, "--set", "numerics.t_end=0.06", *run[:1])
    assert code == 0, stderr
    assert not (out / "animation_preview.mp4").exists()  # the resumed run removed the partial movie
    # and the old run's movie rendered in its folder, not the one the user put elsewhere
    assert not (out / "clips" / "dam.gif").exists() and (tmp_path / "outside.gif").is_file()


def test_a_preview_of_a_resume_that_is_setting_up_is_kept(tmp_path, monkeypatch, capsys):
    """A resume holds the folder while it sets up, with the last run's ended summary still in it: a preview drawn
    then is kept (the resume's end removes it), not taken for one whose run has ended."""
    from sph_taichi.output.lock import FolderLock

    out = tmp_path / "run"
    out.mkdir()
    (out / "config.yaml").write_text((CONFIGS / "dam_break.yaml").read_text())
    (out / "summary.json").write_text(json.dumps({"status": "interrupted"}))

    def draws(folder, *a, **k):
        movie = Path(folder) / "animation_preview.mp4"
        movie.write_bytes(b"partial")
        return [movie]

    monkeypatch.setattr(render, "render_folder", draws)
    with FolderLock(out, "a resume of this test"):
        assert render.cmd_render([str(out), "--quiet"]) == 0
    assert "ended while this preview" not in capsys.readouterr().err
    assert (out / "animation_preview.mp4").is_file()


@pytest.mark.parametrize("end", ["lock released", "summary written"])
def test_a_preview_whose_run_ends_while_it_is_drawn_is_removed(tmp_path, monkeypatch, capsys, end):
    """The run removes animation_preview.mp4 at its end, after it writes its summary; a preview that finishes
    after that end removes its own movie and says how to render the whole run (the drawing itself is stubbed:
    while it runs the lock goes, or the summary stops saying running while the run still holds the lock, drawing
    its picture; before, the preview was kept then, and stayed once the run had let go)."""
    from sph_taichi.output.lock import FolderLock

    out = tmp_path / "run"
    out.mkdir()
    (out / "config.yaml").write_text((CONFIGS / "dam_break.yaml").read_text())
    (out / "summary.json").write_text(json.dumps({"status": "running"}))
    lock = FolderLock(out, "a run of this test").acquire()

    def draws_while_the_run_ends(folder, *a, **k):
        if end == "lock released":
            lock.release()
        else:
            (out / "summary.json").write_text(json.dumps({"status": "ok"}))
        movie = Path(folder) / "animation_preview.mp4"
        movie.write_bytes(b"partial")
        still = Path(folder) / "still_t0.020.png"
        still.write_bytes(b"png")
        return [movie, still]

    monkeypatch.setattr(render, "render_folder", draws_while_the_run_ends)
    assert render.cmd_render([str(out), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "the run ended while this preview was drawn; removed" in err, err
    assert not (out / "animation_preview.mp4").exists() and (out / "still_t0.020.png").is_file()
    if end == "summary written":
        lock.release()

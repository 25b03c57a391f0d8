"""Offscreen movies and stills of a finished run: OUT/frames/*.vtp -> OUT/animation.mp4
(H.264) or .gif, and OUT/still_t<time>.png, drawn with PyVista (VTK) without a display.

``python -m sph_taichi render OUT [options]`` reads the frames and the resolved scene
(config.yaml, whose ``render:`` section gives the defaults); a run with a ``render:`` section
calls the same code when it ends. Particles are drawn as discs of a diameter given in metres
(numerics.dx unless set), so the picture does not change with the image size. Colours of a
scalar field use one range for all frames, so a colour means the same value in every frame.

Offscreen OpenGL: without a display VTK is pointed at its EGL window (Mesa's libEGL) and
then at OSMesa; each is first tried in a child process, since a missing library can crash
the process that tries it. VTK_DEFAULT_OPENGL_WINDOW, when set, is used as given. A machine
with none of them gets a message saying what to install (exit 1).

PyVista, imageio and Pillow are imported inside the functions, so the solver package does not
need them.
"""
from __future__ import annotations

import contextlib
import math
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config.loader import ConfigError, apply_override, parse_override, read_yaml
from ..config.schema import Render
from ..config.validate import render_problems
from . import derived, run_folder
from .logs import command

WATER = (31, 95, 214)    # the heaviest phase
LIGHT = (158, 203, 240)  # phases lighter than LIGHT_RATIO x the heaviest (air)
OTHER = [(214, 39, 40), (44, 160, 44), (255, 127, 14), (148, 103, 189)]
WALL = (128, 128, 128)
BACKGROUND = (255, 255, 255)
TEXT = (0, 0, 0)
LIGHT_RATIO = 0.1   # rho0 below this fraction of the heaviest phase's: a light phase
LIGHT_SCALE = 0.5   # light phases are drawn at this fraction of the point size
MARGIN = 0.03       # around the framed region, as a fraction of its larger edge
BAR_STRIP = 0.17    # fraction of the width kept free for the colour bar or legend
UNITS = {"speed": "m/s", "pressure": "Pa", "density": "kg/m^3", "vorticity": "1/s"}

GL_VAR = "VTK_DEFAULT_OPENGL_WINDOW"
GL_EGL, GL_OSMESA = "vtkEGLRenderWindow", "vtkOSOpenGLRenderWindow"
GL_HELP = ("install Mesa's EGL (Debian/Ubuntu: apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri) or OSMesa "
           "(apt-get install libosmesa6), or run under a virtual X server: xvfb-run -a python -m sph_taichi "
           "render OUT")

FLAGS = {"output": "--output", "stills": "--stills", "field": "--field", "cmap": "--cmap", "range": "--range",
         "size": "--size", "fps": "--fps", "point_size": "--point-size", "walls": "--no-walls",
         "time_stamp": "--no-time", "colorbar": "--no-colorbar"}


class RenderError(Exception):
    """Rendering impossible on this machine (no offscreen OpenGL, encoder failure): exit 1."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))


# --------------------------------------------------------------------------- the run folder
@dataclass
class Run:
    folder: Path
    config_file: Path
    frames: list[tuple[float, Path]]
    dim: int
    lo: np.ndarray
    hi: np.ndarray
    gravity: np.ndarray
    dx: float
    h: float
    phase_names: list[str]
    rho0: list[float]
    render: dict


def _need(cfg: dict, key: str, source: Path):
    node = cfg
    for part in key.split("."):
        if not isinstance(node, dict) or node.get(part) is None:
            raise ConfigError([f"{source}: {key}: required key is missing"])
        node = node[part]
    return node


def load_run(folder) -> Run:
    """The frames (time, file) and the scene numbers the renderer needs; ConfigError if unusable."""
    from .vtk import read_pvd

    folder = Path(folder)
    if not folder.is_dir():
        raise ConfigError([f"{folder}: no such run folder"])
    config_file = folder / "config.yaml"
    if not config_file.is_file():
        raise ConfigError([f"{folder}: no config.yaml, so not a run folder of python -m sph_taichi"])
    pvd = folder / "series.pvd"
    frames = []
    if pvd.is_file():
        try:
            frames = read_pvd(pvd)
        except (ET.ParseError, TypeError, ValueError) as exc:  # a truncated or foreign file
            raise ConfigError([f"{pvd}: not a readable ParaView series ({exc})"]) from None
    if not frames:
        raise ConfigError([(f"{folder}: no frames to render (no series.pvd listing frames/*.vtp; was "
                            "output.frames false, or did the run stop before its first frame?)")])
    missing = [str(f) for _, f in frames if not Path(f).is_file()]
    if missing:
        raise ConfigError([f"{pvd}: frame file {m} is missing" for m in missing[:5]])
    cfg = read_yaml(config_file)
    dim = int(_need(cfg, "dim", config_file))
    lo = np.array(_need(cfg, "domain.min", config_file), float)
    hi = np.array(_need(cfg, "domain.max", config_file), float)
    dx = float(_need(cfg, "numerics.dx", config_file))
    h = dx * float(cfg["numerics"].get("h_over_dx") or 1.3)
    phases = _need(cfg, "phases", config_file)
    try:
        names = [str(p["name"]) for p in phases]
        rho0 = [float(p.get("rho0", 1.0)) for p in phases]
    except (TypeError, KeyError):
        raise ConfigError([f"{config_file}: phases: each phase needs a name"]) from None
    gravity = np.array(cfg.get("gravity") or [0.0] * dim, float)
    section = cfg.get("render") or {}
    if not isinstance(section, dict):
        raise ConfigError([f"{config_file}: render: must be a mapping of render keys (got {section!r})"])
    return Run(folder, config_file, frames, dim, lo, hi, gravity, dx, h, names, rho0, dict(section))


def resolve_options(run: Run, flags: dict | None = None, overrides: list[str] | None = None,
                    arrays: set | None = None) -> Render:
    """Render settings: config.yaml's render section, then ``--set`` overrides, then flags.
    Every problem names where the value came from (the flag, the --set key or the file key)."""
    from pydantic import ValidationError

    data = dict(run.render)
    origin: dict[str, str] = {}
    for text in overrides or []:
        parts, value = parse_override(text)
        if parts[0] == "render" and len(parts) > 1:
            parts = parts[1:]
        apply_override(data, parts, value)
        origin[parts[0]] = f"--set {'.'.join(parts)}"
    for key, value in (flags or {}).items():
        data[key] = value
        origin[key] = FLAGS[key]

    def label(key: str) -> str:
        return origin.get(key, f"{run.config_file}: render.{key}")

    try:
        opts = Render.model_validate(data)
    except ValidationError as exc:
        lines = []
        for err in exc.errors():
            key = str(err["loc"][0]) if err["loc"] else "(render)"
            rest = "".join(f".{p}" for p in err["loc"][1:])
            if err["type"] == "extra_forbidden":
                lines.append(f"{label(key)}{rest}: unknown render key (got {err['input']!r})")
            else:
                lines.append(f"{label(key)}{rest}: {err['msg']} (got {err['input']!r})")
        raise ConfigError(lines) from None
    problems = render_problems(opts, run.dim, arrays, label)
    if problems:
        raise ConfigError(problems)
    return opts


# --------------------------------------------------------------------------- offscreen OpenGL
def _check_packages() -> None:
    import importlib.util

    missing = [m for m in ("pyvista", "imageio", "imageio_ffmpeg", "PIL") if importlib.util.find_spec(m) is None]
    if missing:
        raise RenderError([f"rendering needs the packages {', '.join(missing)}: "
                           "pip install pyvista imageio imageio-ffmpeg pillow"])


_PROBE = """
import sys
import numpy as np
import pyvista as pv
p = pv.Plotter(off_screen=True, window_size=(64, 64))
p.set_background("white")
p.add_mesh(pv.PolyData(np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])), color="blue", point_size=12,
           render_points_as_spheres=True, lighting=False)
p.view_xy()
img = p.screenshot(return_img=True)
print(p.ren_win.GetClassName())
sys.exit(0 if (img[..., 2] > img[..., 0] + 100).any() else 3)
"""
_gl_window: str | None = None


def ensure_offscreen_gl() -> str:
    """Pick a working offscreen OpenGL window for VTK (tried in a child process); its class name."""
    global _gl_window
    if _gl_window is not None:
        return _gl_window
    if os.environ.get(GL_VAR):
        candidates = [os.environ[GL_VAR]]
    elif os.environ.get("DISPLAY"):
        candidates = [None, GL_EGL, GL_OSMESA]  # None: VTK's own choice, an X window on the display
    else:
        candidates = [GL_EGL, GL_OSMESA]
    tried = []
    for window in candidates:
        env = dict(os.environ)
        if window:
            env[GL_VAR] = window
        name = window or "the X display"
        try:
            proc = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True,
                                  timeout=120, check=False)
        except subprocess.TimeoutExpired:
            tried.append(f"{name}: no answer within 120 s")
            continue
        if proc.returncode == 0 and proc.stdout.strip():
            # the window VTK ended up with (it may have fallen back from X by itself): asked for
            # directly from now on, so this process does not retry X and warn about it
            _gl_window = proc.stdout.strip().splitlines()[-1]
            os.environ[GL_VAR] = _gl_window
            return _gl_window
        if proc.returncode < 0:
            tried.append(f"{name}: crashed (signal {-proc.returncode})")
        elif proc.returncode == 3:
            tried.append(f"{name}: draws a blank image")
        else:
            last = [ln for ln in proc.stderr.strip().splitlines() if ln.strip()][-1:] or ["failed"]
            tried.append(f"{name}: {last[0][-200:]}")
    raise RenderError([f"no usable offscreen OpenGL ({'; '.join(tried)})", GL_HELP])


# --------------------------------------------------------------------------- field values
def _fluid(frame: dict) -> np.ndarray:
    kind = frame.get("kind")
    return np.ones(len(frame["points"]), bool) if kind is None else kind != 1


def field_values(frame: dict, field: str, run: Run) -> np.ndarray:
    """The scalar to colour by for every particle (NaN for walls)."""
    n = len(frame["points"])
    fluid = _fluid(frame)
    out = np.full(n, np.nan)
    if field == "speed":
        out[fluid] = derived.speed(frame["velocity"][fluid])
    elif field == "vorticity":
        d = run.dim
        if "mass" in frame and "density" in frame:
            volume = frame["mass"][fluid] / frame["density"][fluid]
        else:
            volume = np.full(int(fluid.sum()), run.dx**d)
        w = derived.vorticity(frame["points"][fluid, :d], frame["velocity"][fluid, :d], volume, run.h)
        out[fluid] = w if d == 2 else np.linalg.norm(w, axis=1)
    else:
        out[fluid] = frame[field][fluid]
    return out


def colour_range(run: Run, opts: Render, quiet: bool) -> tuple[float, float]:
    """The given range, or the 0.5-99.5th percentile of the fluid over all frames."""
    from tqdm import tqdm

    from .vtk import read_frame

    if opts.range is not None:
        return float(opts.range[0]), float(opts.range[1])
    pool = []
    for _, path in tqdm(run.frames, desc="colour range", unit="frame", disable=_no_bar(quiet), file=sys.stderr):
        values = field_values(read_frame(path), opts.field, run)
        values = values[np.isfinite(values)]
        step = max(1, len(values) // 20000)
        pool.append(values[::step])
    values = np.concatenate(pool) if pool else np.zeros(1)
    if values.size == 0:
        values = np.zeros(1)
    lo, hi = np.percentile(values, [0.5, 99.5])
    if opts.field == "vorticity" and run.dim == 2:  # signed: spin either way looks alike
        hi = max(abs(lo), abs(hi))
        lo = -hi
    if not hi > lo:
        pad = 0.01 * abs(lo) if lo != 0 else 1.0
        lo, hi = lo - pad, hi + pad
    return float(lo), float(hi)


# --------------------------------------------------------------------------- drawing
def _hex(rgb) -> str:
    return "#" + "".join(f"{c:02x}" for c in rgb)


class Painter:
    """One offscreen plotter; ``draw(frame, t)`` returns the image (H, W, 3) of a frame."""

    def __init__(self, run: Run, opts: Render, first: dict, clim, time_digits: int):
        import pyvista as pv

        self.pv, self.run, self.opts, self.clim = pv, run, opts, clim
        self.scalar = opts.field != "phase"
        self.digits = time_digits
        W, H = opts.size
        self.plotter = p = pv.Plotter(off_screen=True, window_size=(W, H))
        p.set_background(_hex(BACKGROUND))
        d = run.dim
        self.flat = d == 2

        # groups drawn back to front: light phases, the other phases, walls
        heaviest = max(run.rho0)
        self.groups = []  # (key, phase index or None, rgb, diameter scale)
        others = iter(OTHER)
        order = sorted(range(len(run.phase_names)), key=lambda k: run.rho0[k])
        for k in order:
            light = run.rho0[k] < LIGHT_RATIO * heaviest
            rgb = LIGHT if light else (WATER if run.rho0[k] == heaviest else next(others, WALL))
            self.groups.append((f"phase{k}", k, rgb, LIGHT_SCALE if light else 1.0))
        kind = first.get("kind")
        if opts.walls and kind is not None and (kind == 1).any():
            self.groups.append(("walls", None, WALL, 1.0))
        self.meshes: dict[str, object] = {}
        self.actors: dict[str, object] = {}

        # camera: parallel projection framing the view box; 2D looks down -z
        lo, hi = self._view_box(first)
        up = np.array([0.0, 1.0, 0.0])
        back = np.array([0.0, 0.0, 1.0])  # from the focal point towards the camera
        if d == 3:
            g = run.gravity
            up = -g / np.linalg.norm(g) if np.linalg.norm(g) > 0 else np.array([0.0, 0.0, 1.0])
            axis = int(np.argmax(np.abs(up)))
            e1, e2 = [np.eye(3)[a] for a in range(3) if a != axis]
            back = 0.9 * e1 - 1.4 * e2 + 0.8 * up
            back /= np.linalg.norm(back)
            up = up - np.dot(up, back) * back
            up /= np.linalg.norm(up)
        right = np.cross(-back, up)
        corners = np.array([[lo[0] if i & 1 == 0 else hi[0], lo[1] if i & 2 == 0 else hi[1],
                             (lo[2] if i & 4 == 0 else hi[2]) if d == 3 else 0.0] for i in range(8)])
        u, v = corners @ right, corners @ up
        span_u, span_v = u.max() - u.min(), v.max() - v.min()
        margin = MARGIN * max(span_u, span_v)
        span_u, span_v = span_u + 2 * margin, span_v + 2 * margin
        self.font = max(10, round(0.028 * H))
        strip_right = BAR_STRIP * W if opts.colorbar else 0.0
        strip_top = 1.8 * self.font if opts.time_stamp else 0.0
        Wa, Ha = W - strip_right, H - strip_top
        self.ppm = min(Wa / span_u, Ha / span_v)  # pixels per metre
        centre = corners.mean(axis=0)
        # the box centre goes to the centre of the free area, not of the window
        shift = (Wa / 2 - W / 2) * right + (Ha / 2 - H / 2) * up
        focal = centre - shift / self.ppm
        dist = 10.0 * float(np.linalg.norm(hi - lo)) + 1.0
        cam = p.camera
        cam.focal_point = tuple(focal)
        cam.position = tuple(focal + dist * back)
        cam.up = tuple(up)
        cam.parallel_projection = True
        cam.parallel_scale = H / (2.0 * self.ppm)
        cam.clipping_range = (0.1 * dist, 2.0 * dist)
        self.back = back
        diameter = opts.point_size if opts.point_size is not None else run.dx
        self.diameter = diameter
        # a view box given (a zoom): only the particles in it (to half a diameter) are drawn, so that none lies
        # under the colour bar's strip or the time stamp's
        self.clip = None
        if opts.view is not None:
            self.clip = (lo[:d] - 0.5 * diameter, hi[:d] + 0.5 * diameter)

        self.lut = None
        if self.scalar:
            cmap = opts.cmap or ("coolwarm" if opts.field == "vorticity" and d == 2 else "viridis")
            self.lut = pv.LookupTable(cmap=cmap, n_values=256, scalar_range=clim)
        if opts.colorbar:
            self._legend()
        self.text = None
        if opts.time_stamp:
            self.text = p.add_text("", position=(int(0.012 * W), int(H - 0.3 * self.font)), font_size=self.font,
                                   color=_hex(TEXT), name="time")
            self.text.GetTextProperty().SetVerticalJustificationToTop()

    def _view_box(self, first: dict) -> tuple[np.ndarray, np.ndarray]:
        d = self.run.dim
        if self.opts.view is not None:
            lo, hi = (np.array(c, float) for c in self.opts.view)
        else:
            lo, hi = self.run.lo.copy(), self.run.hi.copy()
            kind = first.get("kind")
            if self.opts.walls and kind is not None and (kind == 1).any():
                wall = first["points"][kind == 1, :d]
                lo = np.minimum(lo, wall.min(axis=0) - 0.5 * self.run.dx)
                hi = np.maximum(hi, wall.max(axis=0) + 0.5 * self.run.dx)
        if d == 2:
            lo, hi = np.append(lo, 0.0), np.append(hi, 0.0)
        return lo, hi

    def _legend(self):
        from vtkmodules.vtkRenderingAnnotation import vtkScalarBarActor

        p = self.plotter
        if self.scalar:
            bar = vtkScalarBarActor()
            bar.SetLookupTable(self.lut)
            bar.SetTitle(f"{self.opts.field} ({UNITS[self.opts.field]})")
            bar.SetNumberOfLabels(5)
            bar.SetLabelFormat("%.3g")
            bar.UnconstrainedFontSizeOn()
            bar.SetPosition(1.0 - BAR_STRIP + 0.02, 0.06)
            bar.SetWidth(BAR_STRIP - 0.04)
            bar.SetHeight(0.78)
            bar.SetVerticalTitleSeparation(max(4, self.font // 2))
            bar.SetBarRatio(0.25)
            for prop, scale in ((bar.GetTitleTextProperty(), 1.0), (bar.GetLabelTextProperty(), 0.85)):
                prop.SetColor(*(c / 255 for c in TEXT))
                prop.SetFontSize(max(8, int(self.font * scale)))
                prop.BoldOff()
                prop.ItalicOff()
                prop.ShadowOff()
            p.add_actor(bar)
        else:
            phases = sorted((g for g in self.groups if g[1] is not None), key=lambda g: -self.run.rho0[g[1]])
            labels = [[self.run.phase_names[k], _hex(rgb)] for _, k, rgb, _ in phases]
            labels += [["walls", _hex(WALL)] for g in self.groups if g[1] is None]
            rows = len(labels)
            p.add_legend(labels=labels, bcolor=None, border=False, face="circle", loc="upper right",
                         size=(BAR_STRIP * 0.9, min(0.9, 0.07 * rows)), name="legend")

    def _points(self, frame: dict, sel: np.ndarray, scale: float) -> np.ndarray:
        pts = np.array(frame["points"][sel], dtype=np.float64)
        if self.flat and scale < 1.0:
            pts -= self.diameter * self.back  # light phases behind the others
        return pts

    def draw(self, frame: dict, t: float, values: np.ndarray | None = None) -> np.ndarray:
        pv, p = self.pv, self.plotter
        kind = frame.get("kind")
        n = len(frame["points"])
        kind = np.zeros(n, np.int32) if kind is None else kind
        phase = frame.get("phase")
        phase = np.zeros(n, np.int32) if phase is None else phase
        shown = np.ones(n, bool)
        if self.clip is not None:
            xy = np.asarray(frame["points"])[:, : self.run.dim]
            shown = np.all((xy >= self.clip[0]) & (xy <= self.clip[1]), axis=1)
        for key, k, rgb, scale in self.groups:
            sel = shown & ((kind == 1) if k is None else ((kind != 1) & (phase == k)))
            if not sel.any():
                if key in self.actors:
                    self.actors[key].SetVisibility(False)
                continue
            mesh = pv.PolyData(self._points(frame, sel, scale))
            colour_by = self.scalar and k is not None
            if colour_by:
                mesh.point_data["value"] = values[sel]
            if key not in self.actors:
                self.meshes[key] = mesh
                # a rasterised disc comes out about half a pixel narrower than asked for
                size = max(1.0, self.diameter * scale * self.ppm + 0.5)
                style = {"render_points_as_spheres": True, "point_size": size, "lighting": not self.flat,
                         "show_scalar_bar": False, "name": key}
                if colour_by:
                    self.actors[key] = p.add_mesh(mesh, scalars="value", cmap=self.lut, **style)
                else:
                    self.actors[key] = p.add_mesh(mesh, color=_hex(rgb), **style)
            else:
                self.meshes[key].copy_from(mesh)
                self.actors[key].SetVisibility(True)
        if self.text is not None:
            self.text.SetInput(f"t = {t:.{self.digits}f} s")
        p.render()  # a no-op before the first screenshot, which renders by itself
        return p.screenshot(return_img=True)

    def close(self):
        self.plotter.close()


# --------------------------------------------------------------------------- writers
class _Movie:
    """Frames to .mp4 (H.264 through imageio-ffmpeg, streamed) or .gif (Pillow, palette per frame),
    written to a temporary name and renamed at the end, so a broken render leaves no movie."""

    def __init__(self, path: Path, size, fps: int):
        self.path = path
        self.tmp = path.with_name(path.stem + ".part" + path.suffix)
        self.gif = path.suffix.lower() == ".gif"
        self.fps = fps
        self.count = 0
        if self.gif:
            self.images = []
        else:
            import imageio_ffmpeg

            self.writer = imageio_ffmpeg.write_frames(
                str(self.tmp), tuple(size), fps=fps, codec="libx264", pix_fmt_out="yuv420p", quality=None,
                macro_block_size=2, ffmpeg_log_level="error",
                output_params=["-crf", "18", "-preset", "medium", "-movflags", "+faststart"])
            self.writer.send(None)

    def append(self, img: np.ndarray) -> None:
        if self.gif:
            from PIL import Image

            self.images.append(Image.fromarray(img).quantize(colors=256, dither=Image.Dither.NONE))
        else:
            self.writer.send(np.ascontiguousarray(img))
        self.count += 1

    def close(self) -> None:
        if self.gif:
            first, *rest = self.images
            first.save(self.tmp, save_all=True, append_images=rest, duration=1000.0 / self.fps, loop=0,
                       optimize=False)
            self.images = []
        else:
            self.writer.close()
        os.replace(self.tmp, self.path)

    def abort(self) -> None:
        if not self.gif:
            with contextlib.suppress(OSError, RuntimeError):  # ffmpeg may be gone already
                self.writer.close()
        self.tmp.unlink(missing_ok=True)


def _no_bar(quiet: bool) -> bool:
    """A bar is drawn on a terminal only: in a log (a batch job's, a pipe) its carriage-return redraws pile up in
    one line, as the run's own progress avoids by writing lines."""
    return quiet or not sys.stderr.isatty()


def _time_digits(times: np.ndarray) -> int:
    steps = np.diff(times)
    steps = steps[steps > 0]
    if steps.size == 0:
        return 3
    return int(min(6, max(3, math.ceil(-math.log10(float(steps.min())) + 1e-9))))


def _nearest_frames(run: Run, opts: Render, label: str, skip_missing: bool = False) -> list[tuple[float, int]]:
    """(time, frame index) of each still; a time with no frame near it is an error, or, with
    ``skip_missing`` (a run that ended early renders what it has), left out with a note."""
    times = np.array([t for t, _ in run.frames])
    steps = np.diff(times)
    tol = 0.5 * float(np.median(steps)) if steps.size else 0.0
    out, problems = [], []
    for t in opts.stills:
        i = int(np.argmin(np.abs(times - t)))
        if abs(times[i] - t) > tol + 1e-9 * (1.0 + abs(t)):
            problem = (f"{label}: no frame near t = {t:g} s; the frames span {times[0]:g} to {times[-1]:g} s "
                       f"(got {t:g})")
            if skip_missing:
                print(f"{problem}: still left out", file=sys.stderr)
                continue
            problems.append(problem)
        out.append((t, i))
    if problems:
        raise ConfigError(problems)
    return out


PREVIEW_TAG = "_preview"  # in the names of what render draws while a run holds the folder


def _overrides_key(overrides, key: str) -> bool:
    """Whether render's --set overrides give ``key`` (or render.``key``)."""
    return any(o.split("=", 1)[0].strip() in (key, f"render.{key}") for o in overrides or [])


def render_folder(folder, flags: dict | None = None, overrides: list[str] | None = None,
                  quiet: bool = False, skip_missing: bool = False, preview: bool = False) -> list[Path]:
    """Render a run folder's movie and stills; the files written. ConfigError for bad input,
    RenderError where this machine cannot render; ``skip_missing`` leaves out stills at times
    the frames do not reach instead of failing. A ``preview`` (a run still going) names its movie with _preview
    (animation_preview.mp4) unless --output names it, and the run's end removes it, so that a movie of part of
    the frames is never left under the final name."""
    from tqdm import tqdm

    from .vtk import read_frame

    run = load_run(folder)
    _check_packages()
    first = read_frame(run.frames[0][1])
    arrays = set(first) - {"points"}
    opts = resolve_options(run, flags, overrides, arrays)
    stills = _nearest_frames(run, opts, FLAGS["stills"] if "stills" in (flags or {}) else
                             f"{run.config_file}: render.stills", skip_missing)
    ensure_offscreen_gl()
    clim = colour_range(run, opts, quiet) if opts.field != "phase" else None
    digits = _time_digits(np.array([t for t, _ in run.frames]))
    painter = Painter(run, opts, first, clim, digits)
    written = []
    W, H = opts.size
    try:
        def image(index: int, frame=None) -> np.ndarray:
            t, path = run.frames[index]
            frame = read_frame(path) if frame is None else frame
            values = field_values(frame, opts.field, run) if painter.scalar else None
            img = painter.draw(frame, t, values)
            if index == 0 and np.ptp(img) == 0:
                raise RenderError([f"no usable offscreen OpenGL: {ensure_offscreen_gl()} drew a blank image",
                                   GL_HELP])
            return img

        image(0, first)  # checks the picture before a long render
        if opts.output is not None:
            path = Path(opts.output)
            path = path if path.is_absolute() else run.folder / path
            if preview and "output" not in (flags or {}) and not _overrides_key(overrides, "output"):
                path = path.with_name(f"{path.stem}{PREVIEW_TAG}{path.suffix}")
            path.parent.mkdir(parents=True, exist_ok=True)
            try:
                movie = _Movie(path, opts.size, opts.fps)
            except (OSError, RuntimeError) as exc:  # no ffmpeg binary, or it refused the options
                raise RenderError([f"{path}: cannot start the encoder: {exc}"]) from None
            try:
                for i in tqdm(range(len(run.frames)), desc="render", unit="frame", disable=_no_bar(quiet),
                              file=sys.stderr):
                    movie.append(image(i, first if i == 0 else None))
                movie.close()
            except BaseException as exc:
                movie.abort()
                if isinstance(exc, (RenderError, KeyboardInterrupt)):
                    raise
                raise RenderError([f"{path}: writing the movie failed: {type(exc).__name__}: {exc}"]) from None
            written.append(path)
            run_folder.note_rendered(run.folder, path)
            if not quiet:
                what = opts.field if opts.field == "phase" else f"{opts.field} in [{clim[0]:.4g}, {clim[1]:.4g}]"
                print(f"movie: {path} ({movie.count} frames, {W}x{H}, {opts.fps} fps, coloured by {what})",
                      flush=True)
        if stills:
            import imageio.v3 as iio

            for t, i in stills:
                path = run.folder / f"still_t{t:.{digits}f}.png"  # a frame written is final: its still too
                iio.imwrite(path, image(i))
                written.append(path)
                if not quiet:
                    print(f"still: {path} (frame at t = {run.frames[i][0]:.{digits}f} s, {W}x{H})", flush=True)
    finally:
        painter.close()
    return written


def render_after_run(folder, quiet: bool) -> int:
    """The end of a run with a render section: 0, or 1 with the problems printed (the run's
    results are untouched either way)."""
    try:
        render_folder(folder, quiet=quiet, skip_missing=True)
    except (ConfigError, RenderError) as exc:
        for line in exc.problems:
            print(line, file=sys.stderr)
        print(f"  rendering failed; the run's results in {folder} are complete: render them again with "
              + command("render", folder), file=sys.stderr)
        return 1
    return 0


# --------------------------------------------------------------------------- command line
def _size(text: str) -> list[int]:
    import argparse

    parts = text.lower().split("x")
    try:
        if len(parts) != 2:
            raise ValueError
        return [int(parts[0]), int(parts[1])]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT in pixels, e.g. 1280x720 (got {text!r})") from None


def _pair(text: str) -> list[float]:
    import argparse

    try:
        values = [float(v) for v in text.split(",")]
        if len(values) != 2:
            raise ValueError
        return values
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LOW,HIGH numbers, e.g. 0,2.5 (got {text!r})") from None


def _times(text: str) -> list[float]:
    import argparse

    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected times in seconds, e.g. 0.2,0.4 (got {text!r})") from None


def render_parser():
    from ..cli import _Parser

    p = _Parser(prog="python -m sph_taichi render",
                description="Render a finished run's frames offscreen to a movie (and stills), without "
                "re-simulating. Defaults come from the run's config.yaml render section.")
    p.add_argument("out", help="run folder (holds series.pvd, frames/ and config.yaml)")
    p.add_argument("--output", help="movie file, .mp4 or .gif (default animation.mp4); a relative name goes into "
                                    "the run folder, an absolute path where it says")
    p.add_argument("--stills", "--frames", dest="stills", type=_times, metavar="T1,T2",
                   help="write still_t<T>.png at these times [s]; only stills unless --output is also given")
    p.add_argument("--field", help="colour by phase (default), speed, pressure, density or vorticity")
    p.add_argument("--cmap", help="matplotlib colour map for a scalar field (viridis; coolwarm for vorticity in 2D)")
    p.add_argument("--range", type=_pair, metavar="LO,HI",
                   help="fixed colour range (default: from all frames); --range=-5,5 for a negative low")
    p.add_argument("--size", type=_size, metavar="WxH", help="image size in pixels (default 1280x720)")
    p.add_argument("--fps", type=int, help="movie frames per second (default 25)")
    p.add_argument("--point-size", dest="point_size", type=float, metavar="M",
                   help="particle diameter in metres (default numerics.dx)")
    p.add_argument("--no-walls", dest="walls", action="store_false", default=None, help="hide wall particles")
    p.add_argument("--no-time", dest="time_stamp", action="store_false", default=None, help="no time stamp")
    p.add_argument("--no-colorbar", dest="colorbar", action="store_false", default=None,
                   help="no colour bar or phase legend")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="any render key, e.g. --set view=[[0,0],[0.3,0.3]] (repeatable)")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no summary lines")
    return p


def _say_if_incomplete(folder: Path) -> None:
    """A note on stderr when the folder's run did not end "ok": the movie shows what it left."""
    from .status import folder_status

    if not (folder / "series.pvd").is_file():
        return  # no frames: render_folder says so
    try:
        info = folder_status(folder)
    except ConfigError:
        return  # not a run folder: render_folder says so
    if info["state"] != "ok":
        until = f" up to t = {info['t']:.6g} s" if "t" in info else ""
        print(f"{folder}: the run did not end ok ({info['state']}); rendering its frames{until}", file=sys.stderr)


def _summary_text(folder: Path) -> str | None:
    try:
        return (folder / "summary.json").read_text()
    except OSError:
        return None


def _run_ended(folder: Path, before: str | None) -> bool:
    """Whether the run's summary.json, ``before`` when the preview started, has since been written anew with an
    end (not "running"). A resume that holds the folder but is still setting up has left the last run's ended
    summary as it was; unreadable counts as not ended."""
    import json

    now = _summary_text(folder)
    if now is None or now == before:
        return False
    try:
        return json.loads(now).get("status") != "running"
    except (ValueError, AttributeError):
        return False


def cmd_render(argv: list[str]) -> int:
    """``python -m sph_taichi render OUT``: 0 done, 2 bad folder or options, 1 cannot render here."""
    args = render_parser().parse_args(argv)
    flags = {key: getattr(args, key) for key in FLAGS if getattr(args, key) is not None}
    if "stills" in flags and "output" not in flags:
        flags["output"] = None
    from .lock import holder

    busy = holder(args.out)
    summary_before = _summary_text(Path(args.out))
    if busy is not None:  # a preview: the run renders its own movie at its end (if its config asks for one)
        print(f"{args.out}: a run is still going there ({busy}); rendering the frames written so far (a movie "
              f"named *{PREVIEW_TAG}, which the run's end removes)", file=sys.stderr)
    else:
        _say_if_incomplete(Path(args.out))
    # stills from the run's own config at times its frames do not reach (a run ended early, or run shorter
    # with --set numerics.t_end) are left out with a note, as at the run's end; stills asked for here must exist
    own_stills = "stills" not in flags and not _overrides_key(args.overrides, "stills")
    try:
        written = render_folder(args.out, flags, args.overrides, quiet=args.quiet, skip_missing=own_stills,
                                preview=busy is not None)
        if busy is not None and (holder(args.out) is None or _run_ended(Path(args.out), summary_before)):
            # the run ended while the preview was drawn: its end removes previews after it writes its summary,
            # so a summary that no longer says running may have come before this movie was there
            for path in written:
                if any(path.match(pattern) for pattern in run_folder.PREVIEWS):
                    path.unlink(missing_ok=True)  # the run's end did not see it: removed here, as promised
                    print(f"{path}: the run ended while this preview was drawn; removed (render the whole run "
                          f"with {command('render', args.out)})", file=sys.stderr)
    except RenderError as exc:
        for line in exc.problems:
            print(line, file=sys.stderr)
        return 1
    return 0

"""The run folder of contract.md: config.yaml, params.json, diagnostics.csv, frames/*.vtp,
series.pvd and summary.json, and checkpoint.npz (sph_taichi/checkpoint.py).

Frames are written by a background thread (VTK's writer releases the GIL), so the solver
only waits for the copy out of Taichi; the checkpoint is written by the same thread after
them. summary.json says "running" until the run ends; a folder whose summary does not say
"ok" is not a complete result.
"""
import csv
import queue
import shutil
import threading
import time
from pathlib import Path

import yaml

from ..config.loader import ConfigError
from .lock import NAME as LOCK_NAME
from .logs import CsvLog, csv_rows, replacing, write_json
from .vtk import write_pvd, write_vtp

REDRAWN = ("diagnostics.png", "diagnostics_preview.png")  # drawn when a run or resume ends (output/plot.py)
STALE = ("config.yaml", "params.json", "diagnostics.csv", "series.pvd", "summary.json", "unstable.vtp") + REDRAWN
STALE_DIRS = ("frames", "probes", "checkpoint_probes")
CHECKPOINT = "checkpoint.npz"


PREVIEWS = ("animation_preview.*",)  # render's movie of part of the frames while a run goes (output/render.py)


def remove_previews(path: Path) -> None:
    """What render drew of a run still going (animation_preview.mp4): partial, so gone when a run starts or ends
    (its stills are of frames written whole, and stay)."""
    gone = set()
    for pattern in PREVIEWS:
        for old in Path(path).glob(pattern):
            old.unlink(missing_ok=True)
            gone.add(old.name)
    listed = Path(path) / RENDERED
    if gone and listed.is_file():  # the list of render's movies names them no more
        known = listed.read_text().splitlines()
        listed.write_text("".join(f"{name}\n" for name in known if name not in gone))


RENDERED = "rendered.txt"  # the movies render wrote in this folder, one path relative to it a line


def note_rendered(folder: Path, movie: Path) -> None:
    """Remember a movie render wrote inside ``folder`` (under whatever name --output gave it), so that the next
    run or resume there removes it with the rest of the old renders; one outside the folder is the user's."""
    folder = Path(folder).resolve()
    try:
        rel = Path(movie).resolve().relative_to(folder)
    except ValueError:
        return
    listed = folder / RENDERED
    known = listed.read_text().splitlines() if listed.is_file() else []
    if rel.as_posix() not in known:
        with open(listed, "a") as fh:
            fh.write(rel.as_posix() + "\n")


def remove_rendered(folder: Path) -> None:
    """The movies of rendered.txt (none outside the folder, whatever the file says), then the list itself."""
    folder = Path(folder).resolve()
    listed = folder / RENDERED
    if not listed.is_file():
        return
    for line in listed.read_text().splitlines():
        movie = (folder / line.strip()).resolve()
        if line.strip() and movie.is_relative_to(folder) and movie.is_file():
            movie.unlink()
    listed.unlink()


RUN_MADE = ("summary.json", "params.json", "diagnostics.csv", "series.pvd", CHECKPOINT, LOCK_NAME)


def foreign_folder(path: Path) -> str | None:
    """Why a new run must not go into ``path``, or None: a run clears what an earlier run left in its folder
    (frames/, probes/, config.yaml, the renders), so it goes only into a new or empty folder or one that an
    earlier run made (a file only a run writes tells it: summary.json, params.json, diagnostics.csv, series.pvd,
    checkpoint.npz or the lock file), never over a user's own files."""
    path = Path(path)
    if not path.is_dir():
        return None  # new (FolderLock refuses a file)
    names = sorted(p.name + ("/" if p.is_dir() else "") for p in path.iterdir())
    if not names or any((path / m).is_file() for m in RUN_MADE):
        return None
    shown = ", ".join(names[:5]) + (f" and {len(names) - 5} more" if len(names) > 5 else "")
    return (f"holds files that are not a run's ({shown}); a run clears what an earlier run left in its folder, so "
            f"give a new or empty folder, or that of an earlier run")


class FrameWriter:
    """Writes frames in a worker thread; at most ``depth`` frames wait in memory."""

    def __init__(self, folder: Path, compress: bool, depth: int = 2, entries=()):
        self.folder = folder
        self.frames_dir = folder / "frames"
        self.frames_dir.mkdir(parents=True, exist_ok=True)
        self.compress = compress
        self.entries: list[tuple[float, str]] = [tuple(e) for e in entries]  # those of a resumed run's frames
        self.write_s = 0.0
        self._q: queue.Queue = queue.Queue(maxsize=depth)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._work, name="frame-writer", daemon=True)
        self._thread.start()

    def _work(self):
        while True:
            item = self._q.get()
            if item is None:
                self._q.task_done()
                return
            try:
                if self._error is None and callable(item):  # a task queued behind the frames (a checkpoint)
                    item()
                elif self._error is None:
                    index, t, points, data = item
                    t0 = time.perf_counter()
                    name = f"frame_{index:05d}.vtp"
                    write_vtp(self.frames_dir / name, points, data, self.compress)
                    self.entries.append((t, f"frames/{name}"))
                    write_pvd(self.folder / "series.pvd", self.entries)
                    self.write_s += time.perf_counter() - t0
            except BaseException as exc:  # reported by the main thread
                self._error = exc
            finally:
                self._q.task_done()

    def put(self, index: int, t: float, points, data) -> None:
        if self._error is not None:
            raise RuntimeError(f"writing a frame or the checkpoint failed: {self._error}") from self._error
        self._q.put((index, t, points, data))

    def put_task(self, task) -> None:
        """Run ``task()`` in the writer thread after the frames queued before it (so a checkpoint on disk
        never names a frame that is not)."""
        if self._error is not None:
            raise RuntimeError(f"writing a frame or the checkpoint failed: {self._error}") from self._error
        self._q.put(task)

    def close(self) -> None:
        self._q.put(None)
        try:
            self._thread.join()
        except KeyboardInterrupt:  # a second Ctrl-C or SIGTERM: what is queued (a frame or two, a checkpoint) is
            self._thread.join()    # still written whole before the stop goes on, so the folder can be resumed
            raise
        if self._error is not None:
            raise RuntimeError(f"writing a frame or the checkpoint failed: {self._error}") from self._error


class RunFolder:
    def __init__(self, path: Path, frames: bool = True, compress: bool = True, resume: dict | None = None):
        """A new run's folder (what an earlier run left there goes), or with ``resume`` (the checkpoint's
        {"out_index", "entries", "step"}) the folder of a run going on from its checkpoint: the frames and the
        diagnostics rows after it go, as do unstable.vtp and the renders, and the rest stays."""
        self.path = Path(path)
        self.path.mkdir(parents=True, exist_ok=True)
        self.resume = resume
        kept_rows = self._kept_diagnostics(resume["step"]) if resume is not None else None  # before any change
        stale = STALE + (CHECKPOINT, CHECKPOINT + ".part") if resume is None else \
            ("unstable.vtp", "series.pvd") + REDRAWN
        for name in stale:
            (self.path / name).unlink(missing_ok=True)
        if resume is None:
            for name in STALE_DIRS:
                shutil.rmtree(self.path / name, ignore_errors=True)
        else:
            self._trim(resume, kept_rows)
        for pattern in ("animation.*", "still_t*.png"):
            for old in self.path.glob(pattern):
                old.unlink()
        remove_rendered(self.path)
        remove_previews(self.path)
        entries = resume["entries"] if resume is not None else ()
        self.frames = FrameWriter(self.path, compress, entries=entries) if frames else None
        if self.frames is not None and entries:
            write_pvd(self.path / "series.pvd", self.frames.entries)
        self.diagnostics: CsvLog | None = None

    def _kept_diagnostics(self, step: int) -> list[list[str]] | None:
        """diagnostics.csv's header and its rows up to ``step`` (the checkpoint's); a row that is cut short or
        has no step number (a crash while it was written) goes. ConfigError if the file has no step column."""
        diag = self.path / "diagnostics.csv"
        head, rows = csv_rows(diag)
        if not head:
            return None
        if "step" not in head:
            raise ConfigError([f"{diag}: no step column in its header, so not this run's diagnostics"])
        col = head.index("step")
        kept = [head]
        for r in rows:
            try:
                if int(r[col]) <= step:
                    kept.append(r)
            except ValueError:
                continue
        return kept

    def _trim(self, resume: dict, kept_rows: list[list[str]] | None) -> None:
        """Drop what a run wrote after its checkpoint: later frames and diagnostics rows."""
        keep = {rel for _, rel in resume["entries"]}
        for f in (self.path / "frames").glob("frame_*.vtp"):
            if f"frames/{f.name}" not in keep:
                f.unlink()
        if kept_rows is not None:
            diag = self.path / "diagnostics.csv"
            with replacing(diag, diag.with_name(diag.name + ".part")) as tmp, open(tmp, "w", newline="") as fh:
                csv.writer(fh).writerows(kept_rows)

    def write_checkpoint(self, arrays: dict) -> None:
        """checkpoint.npz from the arrays of checkpoint.collect: in the frame writer's thread after the frames
        before it, or here without frames."""
        from ..checkpoint import write

        path = self.path / CHECKPOINT
        if self.frames is not None:
            self.frames.put_task(lambda: write(path, arrays))
        else:
            write(path, arrays)

    def write_config(self, data: dict) -> None:
        (self.path / "config.yaml").write_text(yaml.safe_dump(data, sort_keys=False))

    def write_params(self, data: dict) -> None:
        write_json(self.path / "params.json", data)

    def write_summary(self, data: dict) -> None:
        write_json(self.path / "summary.json", data)

    def open_diagnostics(self, columns: list[str]) -> None:
        append = self.resume is not None and (self.path / "diagnostics.csv").is_file()
        self.diagnostics = CsvLog(self.path / "diagnostics.csv", columns, append=append)

    def write_unstable(self, points, data, compress: bool = True) -> None:
        write_vtp(self.path / "unstable.vtp", points, data, compress)

    def close_after_error(self) -> None:
        """close() on the way out of an error: the writer finishes what is queued, its own error (if any) is left
        to the one under way."""
        try:
            self.close()
        except RuntimeError:
            pass

    def close(self) -> None:
        try:
            if self.frames is not None:
                self.frames.close()
        finally:
            if self.diagnostics is not None:
                self.diagnostics.close()

"""The run folder of contract.md: config.yaml, params.json, diagnostics.csv, frames/*.vtp,
series.pvd and summary.json.

Frames are written by a background thread (VTK's writer releases the GIL), so the solver
only waits for the copy out of Taichi. summary.json says "running" until the run ends;
a folder whose summary does not say "ok" is not a complete result.
"""
import queue
import shutil
import threading
import time
from pathlib import Path

import yaml

from .logs import CsvLog, write_json
from .vtk import write_pvd, write_vtp

STALE = ("config.yaml", "params.json", "diagnostics.csv", "series.pvd", "summary.json", "unstable.vtp")
STALE_DIRS = ("frames", "probes")


class FrameWriter:
    """Writes frames in a worker thread; at most ``depth`` frames wait in memory."""

    def __init__(self, folder: Path, compress: bool, depth: int = 2):
        self.folder = folder
        self.frames_dir = folder / "frames"
        self.frames_dir.mkdir(parents=True, exist_ok=True)
        self.compress = compress
        self.entries: list[tuple[float, str]] = []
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
            index, t, points, data = item
            try:
                if self._error is None:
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
            raise RuntimeError(f"writing a frame failed: {self._error}") from self._error
        self._q.put((index, t, points, data))

    def close(self) -> None:
        self._q.put(None)
        self._thread.join()
        if self._error is not None:
            raise RuntimeError(f"writing a frame failed: {self._error}") from self._error


class RunFolder:
    def __init__(self, path: Path, frames: bool = True, compress: bool = True):
        self.path = Path(path)
        self.path.mkdir(parents=True, exist_ok=True)
        for name in STALE:
            (self.path / name).unlink(missing_ok=True)
        for name in STALE_DIRS:
            shutil.rmtree(self.path / name, ignore_errors=True)
        for pattern in ("animation.*", "still_t*.png"):
            for old in self.path.glob(pattern):
                old.unlink()
        self.frames = FrameWriter(self.path, compress) if frames else None
        self.diagnostics: CsvLog | None = None

    def write_config(self, data: dict) -> None:
        (self.path / "config.yaml").write_text(yaml.safe_dump(data, sort_keys=False))

    def write_params(self, data: dict) -> None:
        write_json(self.path / "params.json", data)

    def write_summary(self, data: dict) -> None:
        write_json(self.path / "summary.json", data)

    def open_diagnostics(self, columns: list[str]) -> None:
        self.diagnostics = CsvLog(self.path / "diagnostics.csv", columns)

    def write_unstable(self, points, data, compress: bool = True) -> None:
        write_vtp(self.path / "unstable.vtp", points, data, compress)

    def close(self) -> None:
        try:
            if self.frames is not None:
                self.frames.close()
        finally:
            if self.diagnostics is not None:
                self.diagnostics.close()

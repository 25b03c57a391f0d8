"""One process at a time in a run folder.

A run or a resume holds an exclusive advisory lock (flock) on ``OUT/.sph_taichi.lock`` from before it changes
anything in OUT until it has finished (render included). A second run or resume of the same folder is refused
with the holder's process id and start time, and the folder is left alone. The operating system drops the lock
when its process ends, however it ends (a kill -9 too), so a lock is never left behind; the file itself stays,
and is never deleted (a new file would be a new lock beside one still held). Where flock does not exist (not
POSIX), or the file system refuses locks, the folder is not locked (with a warning in the second case).
"""
from __future__ import annotations

import errno
import json
import os
import platform
import sys
import time
import warnings
from pathlib import Path

from ..config.loader import ConfigError

NAME = ".sph_taichi.lock"
HELD = (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK)  # flock's answers when another process holds the lock

try:
    import fcntl
except ImportError:  # not POSIX: no lock
    fcntl = None


class FolderLock:
    """``with FolderLock(out, "run configs/x.yaml"):`` holds OUT's lock, or raises ConfigError naming the run
    that holds it. ``what`` says in the lock file what the holder is doing."""

    def __init__(self, folder: Path, what: str):
        self.folder = Path(folder)
        self.what = what
        self._fh = None

    def acquire(self, patience_s: float = 1.0) -> "FolderLock":
        """Take the lock, trying for ``patience_s`` (holder() takes a shared lock for a moment) before refusing."""
        if fcntl is None:
            return self
        path = self.folder / NAME
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            fh = open(path, "a+")
        except OSError as exc:  # a file where the folder should be, no permission to write there
            raise ConfigError([f"{self.folder}: cannot be the run folder ({exc.strerror}: {exc.filename})"]) from None
        deadline = time.monotonic() + patience_s
        while True:
            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except OSError as exc:
                if exc.errno not in HELD:  # no locks here (some NFS mounts)
                    fh.close()
                    warnings.warn(f"{path}: cannot lock the run folder ({exc}); nothing stops a second run in it",
                                  stacklevel=2)
                    return self
                if time.monotonic() < deadline:
                    time.sleep(0.05)
                    continue
                fh.seek(0)
                holder = _describe(fh.read())
                fh.close()
                raise ConfigError([f"{self.folder}: in use by another run ({holder}); wait until it ends, or give "
                                   f"this one another folder (--out)"]) from None
        fh.seek(0)
        fh.truncate()
        fh.write(json.dumps({"pid": os.getpid(), "host": platform.node(), "what": self.what,
                             "since": time.strftime("%Y-%m-%dT%H:%M:%S"), "argv": sys.argv}) + "\n")
        fh.flush()
        self._fh = fh
        return self

    def release(self) -> None:
        if self._fh is not None:
            fcntl.flock(self._fh.fileno(), fcntl.LOCK_UN)
            self._fh.close()
            self._fh = None

    def __enter__(self) -> "FolderLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def _describe(text: str) -> str:
    """The holder as its lock file names it (it may be empty: the holder had not written it yet)."""
    try:
        d = json.loads(text)
        return f"{d['what']}, process {d['pid']} on {d['host']} since {d['since']}"
    except (ValueError, KeyError, TypeError):
        return "a process that has not said which yet"


def holder(folder: Path) -> str | None:
    """The process that holds ``folder``'s lock now, as its lock file names it; None if none does (or locks do
    not work here). Asks with a shared lock, taken and dropped at once."""
    path = Path(folder) / NAME
    if fcntl is None or not path.is_file():
        return None
    with open(path) as fh:
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError as exc:
            return _describe(fh.read()) if exc.errno in HELD else None
        fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
    return None

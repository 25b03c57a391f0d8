"""CSV diagnostics and JSON documents, written so that a crash leaves readable files."""
import atexit
import csv
import json
import math
import os
import shlex
from contextlib import contextmanager
from pathlib import Path


def duration(s: float) -> str:
    """A wall time as a person reads it: seconds, then minutes from 2 min, hours from 2 h."""
    return f"{s:.0f} s" if s < 120 else f"{s / 60:.0f} min" if s < 7200 else f"{s / 3600:.1f} h"


def command(*words) -> str:
    """A command of this package as a person can paste it into a shell: a folder with spaces or quotes in its
    name is quoted."""
    return " ".join(["python -m sph_taichi"] + [shlex.quote(str(w)) for w in words])


_UNFINISHED: set[Path] = set()  # temporary files being written now, in any thread


@atexit.register
def _remove_unfinished() -> None:
    """At exit, the temporary files of writes still going: a frame the writer thread (a daemon) had begun when
    repeated Ctrl-Cs ended the process would be left half written beside the frames."""
    for tmp in list(_UNFINISHED):
        tmp.unlink(missing_ok=True)


@contextmanager
def replacing(path: Path, tmp: Path):
    """Yields ``tmp`` to be written; then renames it onto ``path``, so a reader sees the old file or the new one,
    never part of one. A write that fails or is interrupted (a full disk, Ctrl-C) removes ``tmp`` and the error
    goes on, as does the exit of the process during the write: no partial file is left beside the result."""
    tmp = Path(tmp)
    _UNFINISHED.add(tmp)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    finally:
        _UNFINISHED.discard(tmp)


def write_json(path: Path, data: dict) -> None:
    with replacing(path, Path(str(path) + ".part")) as tmp:
        tmp.write_text(json.dumps(_clean(data), indent=2, sort_keys=False) + "\n")


def _clean(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else str(obj)
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if hasattr(obj, "item"):
        return _clean(obj.item())
    return obj


class CsvLog:
    """Rows with a fixed header, flushed after each row."""

    def __init__(self, path: Path, columns: list[str], append: bool = False):
        """``append``: go on writing a file with this header (a resumed run)."""
        self.columns = list(columns)
        self._fh = open(path, "a" if append else "w", newline="")
        self._w = csv.writer(self._fh)
        if not append:
            self._w.writerow(self.columns)
        self._fh.flush()

    def write(self, row: dict) -> None:
        self._w.writerow([_fmt(row.get(c, "")) for c in self.columns])
        self._fh.flush()

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.close()


def _fmt(v):
    if isinstance(v, float):
        return f"{v:.10g}"
    return v


def read_csv(path) -> dict[str, list]:
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        return {}
    out = {k: [] for k in rows[0]}
    for r in rows:
        for k, v in r.items():
            try:
                out[k].append(float(v))
            except (TypeError, ValueError):
                out[k].append(v)
    return out


def csv_rows(path) -> tuple[list[str], list[list[str]]]:
    """A CSV log's header and its complete rows (one cut short by a crash, or blank, left out); ([], []) for an
    empty or missing file."""
    path = Path(path)
    if not path.is_file():
        return [], []
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        return [], []
    return rows[0], [r for r in rows[1:] if len(r) == len(rows[0])]

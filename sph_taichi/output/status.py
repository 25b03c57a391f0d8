"""``python -m sph_taichi status OUT [--json]``: where the run in a folder stands.

Running (a process holds the folder's lock: which one, how far, how fast, about how long to go), ended (the
summary's status and message), or gone without a word: summary.json says "running" but no process holds the
folder, as after a kill -9 or a machine that went down. Where the folder has a checkpoint to go on from, the
resume command is printed. Reads only the small files (and the checkpoint's meta entry); runs no Taichi.
"""
from __future__ import annotations

import json
import sys
import zipfile
from pathlib import Path

import yaml

from ..config.loader import ConfigError
from .logs import command, csv_rows, duration


def _parser():
    from ..cli import _Parser

    p = _Parser(prog="python -m sph_taichi status", description="Say where the run in a folder stands: running "
                "(and how far), ended (how), or gone without a word (killed); and how to go on.")
    p.add_argument("out", help="the run's folder")
    p.add_argument("--json", action="store_true", help="print it as JSON")
    return p


def _rows(folder: Path) -> list[dict]:
    """diagnostics.csv's complete rows, as numbers."""
    head, rows = csv_rows(folder / "diagnostics.csv")
    out = []
    for r in rows:
        d = dict(zip(head, r))
        try:
            out.append({"t": float(d["t"]), "step": int(d["step"]), "wall_s": float(d["wall_s"]),
                        "n_active": int(d["n_active"])})
        except (KeyError, ValueError):
            continue
    return out


def _last_segment(rows: list[dict], after_step: int | None) -> list[dict]:
    """The rows of the process that wrote the folder last: those after ``after_step`` for a resume (the step it
    went on from), else those since the wall clock last started again."""
    if after_step is not None:
        return [r for r in rows if r["step"] > after_step]
    start = 0
    for i in range(1, len(rows)):
        if rows[i]["wall_s"] < rows[i - 1]["wall_s"]:
            start = i
    return rows[start:]


def _checkpoint_time(folder: Path) -> float | None:
    import numpy as np

    path = folder / "checkpoint.npz"
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            return float(json.loads(z["meta"].tobytes().decode())["solver"]["t"])
    except (OSError, ValueError, KeyError, zipfile.BadZipFile):
        return None


def folder_status(out: Path) -> dict:
    """What status prints, as a dict; ConfigError if ``out`` is not a run folder."""
    from .lock import NAME, holder

    out = Path(out)
    if not (out / "config.yaml").is_file():
        raise ConfigError([f"{out}: no config.yaml, so not a run folder"])
    unreadable = False
    try:
        summary = json.loads((out / "summary.json").read_text())
    except (OSError, ValueError):
        summary, unreadable = {}, (out / "summary.json").exists()
    if not isinstance(summary, dict):
        summary, unreadable = {}, True
    try:
        t_end = float(yaml.safe_load((out / "config.yaml").read_text())["numerics"]["t_end"])
    except (OSError, ValueError, KeyError, TypeError, yaml.YAMLError):
        t_end = None
    busy = holder(out)
    said = summary.get("status")
    if busy is not None:
        state = "running"
    elif said in (None, "running"):  # no process says so: it went without writing its end
        state = "gone" if (out / NAME).is_file() else "unknown"
    else:
        state = said
    resumed = summary.get("resumed_at") if said == "running" else None
    rows = _rows(out)
    info = {"folder": str(out), "state": state, "summary_status": said, "held_by": busy, "t_end": t_end,
            "message": summary.get("message"), "stopped_by": summary.get("stopped_by"),
            "summary_unreadable": unreadable, "checkpoint_t": _checkpoint_time(out)}
    if rows:
        last = rows[-1]
        info.update({"t": last["t"], "step": last["step"], "n_active": last["n_active"]})
    own = _last_segment(rows, int(resumed["step"]) if isinstance(resumed, dict) and "step" in resumed else None)
    if own and state == "running":  # the pace of the process now running, from its own rows
        info["wall_s"] = own[-1]["wall_s"]
        if len(own) > 1 and own[-1]["wall_s"] > own[0]["wall_s"] and t_end is not None:
            rate = (own[-1]["t"] - own[0]["t"]) / (own[-1]["wall_s"] - own[0]["wall_s"])
            info["simulated_s_per_wall_s"] = rate
            info["wall_s_to_go"] = (t_end - last["t"]) / rate if rate > 0 else None
    for k in ("t", "steps", "loop_s", "started", "finished"):
        if k in summary and state != "running":
            info["summary_" + k] = summary[k]  # as the file has it (a NaN time is text there, so --json stays JSON)
    return info


def _number(value):
    """A number of summary.json as a float: its non-finite ones are kept as text ("nan"); None if it is neither."""
    try:
        return float(value) if isinstance(value, (int, float, str)) else None
    except ValueError:
        return None


def _lines(info: dict) -> list[str]:
    out, state = info["folder"], info["state"]
    t_end = info["t_end"]
    of = f" of {t_end:g} s ({100 * info['t'] / t_end:.1f} %)" if t_end and "t" in info else ""
    where = (f"t = {info['t']:.6g} s{of}, step {info['step']:,}, {info['n_active']:,} particles"
             if "t" in info else "no output yet")
    if state == "running":
        since = f", {info['wall_s']:.0f} s of wall time since it started" if "wall_s" in info else ""
        lines = [f"{out}: running ({info['held_by']})", f"  at its last output: {where}{since}"]
        if info.get("simulated_s_per_wall_s"):
            go = info.get("wall_s_to_go")
            lines.append(f"  {info['simulated_s_per_wall_s']:.4g} simulated s per wall s"
                         + (f": about {duration(go)} to go" if go is not None else ""))
        if "t" in info:
            lines.append(f"  its history so far: {command('plot', out)}")
    elif state == "gone":
        says = "says running" if info["summary_status"] == "running" else \
            "cannot be read" if info.get("summary_unreadable") else "is missing"
        lines = [f"{out}: gone: summary.json {says}, but no process holds the folder (killed, or the machine "
                 f"went down)", f"  its last output: {where}"]
    elif state == "unknown":
        lines = [f"{out}: summary.json says {info['summary_status'] or 'nothing'}, and the folder has no lock "
                 f"file to tell whether a run is going (a run of an older version)", f"  its last output: {where}"]
    else:
        t = _number(info.get("summary_t"))
        done = f": t = {t:.6g} s in {info.get('summary_steps', 0):,} steps" if t is not None else ""
        ended = "finished" if state == "ok" else "ended"  # an interrupted or unstable run did not finish
        lines = [f"{out}: {state}{done}" + (f" ({ended} {info['summary_finished']})"
                                            if info.get("summary_finished") else "")]
        if info.get("message") and (state != "ok" or info.get("stopped_by") == "max_steps"):
            lines.append(f"  {info['message']}")
    if info["checkpoint_t"] is not None and state != "running":
        more = ""
        if state == "ok":
            key = "max_steps" if info.get("stopped_by") == "max_steps" else "t_end"
            more = f" --set numerics.{key}=..."
        lines.append(f"  checkpoint at t = {info['checkpoint_t']:.6g} s: go on with "
                     f"{command('resume', out)}{more}")
    return lines


def cmd_status(argv: list[str]) -> int:
    args = _parser().parse_args(argv)
    info = folder_status(Path(args.out))
    if args.json:
        json.dump(info, sys.stdout, indent=2)
        print()
    else:
        print("\n".join(_lines(info)))
    return 0

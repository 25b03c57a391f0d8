"""checkpoint.npz: everything a run needs to go on from an output time, bit for bit.

A run writes it at every output time (output.checkpoint) and after its last step, replacing the one before;
``python -m sph_taichi resume OUT`` continues from it. It holds every Taichi field of the solver (the particle
state, the link cells, the counters and the parameters' struct: whatever a later step reads), the few numbers the
solver keeps in Python (time, step count, the step before's length, the last step's maxima), the time loop's
state (stage, output schedule, counters of earlier stages, step-limit counts), the probes' sums and how many
samples their logs in checkpoint_probes/ hold (appended at each checkpoint), and for a run past its first stage
the particle set that stage's solver was built from (field shapes, such as the capacity and the mixing length's
raster, follow from it). A resumed run then takes the same steps as one that
never stopped (tests/test_checkpoint.py compares them bit for bit).
"""
from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path

import numpy as np

from . import __version__
from .config.loader import scene_to_dict
from .field_copy import CopyGroup, group_key, leaves
from .output.logs import replacing

FORMAT = 1
NAME = "checkpoint.npz"
# the solver's state in Python attributes (everything else of it is set up from the params)
SOLVER_ATTRS = ("t", "steps", "dt_prev", "added", "last_stats")
# the run folder's keys that a resume may change: none of them is compiled in or held in a field
RESUMABLE = ("numerics.t_end", "numerics.max_steps", "numerics.cfl", "numerics.cfl_force", "numerics.cfl_viscous",
             "output.interval", "runtime.threads", "render")


def _is_field(v) -> bool:
    from taichi.lang.field import Field
    from taichi.lang.struct import StructField

    return isinstance(v, (Field, StructField))


def solver_fields(solver) -> dict[str, object]:
    """Every Taichi field reachable from the solver through its own objects (state, link cells, rasters), by a
    dotted path, each once."""
    out: dict[str, object] = {}
    seen: set[int] = set()

    def walk(obj, prefix: str, depth: int):
        for name, v in vars(obj).items():
            if _is_field(v):
                if id(v) not in seen:
                    seen.add(id(v))
                    out[prefix + name] = v
            elif depth < 3 and hasattr(v, "__dict__") and type(v).__module__.startswith("sph_taichi") \
                    and name != "params":
                walk(v, prefix + name + ".", depth + 1)

    walk(solver, "", 0)
    return out


def _groups(solver) -> list[CopyGroup]:
    """The solver's fields in copy groups, made once per solver (kept on it, outside the fields' walk)."""
    got = solver.__dict__.get("_checkpoint_groups")
    if got is None:
        by: dict[tuple, list] = {}
        for name, f in leaves(solver_fields(solver)):
            by.setdefault(group_key(f), []).append((name, f))
        got = [CopyGroup([n for n, _ in items], [f for _, f in items], *key) for key, items in by.items()]
        solver.__dict__["_checkpoint_groups"] = got  # a list: solver_fields does not look into it
    return got


PROBE_LOG = "checkpoint_probes"  # the probes' samples, appended at each checkpoint (one file per probe)
PROBE_SUMS = ("sum", "sum2", "sum_fluid", "count_fluid")  # a probe's running sums (probes.Probe.add)


def _probe_log(folder: Path, i: int) -> Path:
    return Path(folder) / PROBE_LOG / f"probe_{i}.f8"


def flush_probe_samples(sim, folder: Path) -> None:
    """Append the probes' samples taken since the last checkpoint to their logs in ``folder`` (records of t and
    the sampled values, float64): a checkpoint then names only how many there are, so its size does not grow
    with the length of the run."""
    if sim.probes is None:
        return
    for i, p in enumerate(sim.probes.probes):
        new = p.samples[p.flushed:]
        if not new:
            continue
        path = _probe_log(folder, i)
        path.parent.mkdir(parents=True, exist_ok=True)
        records = np.concatenate([np.asarray(p.times[p.flushed:], float)[:, None],
                                  np.stack(new).reshape(len(new), -1)], axis=1)
        with open(path, "ab") as fh:
            fh.write(records.astype("<f8").tobytes())
        p.flushed = len(p.samples)


def collect(sim, loop: dict) -> dict[str, np.ndarray]:
    """The arrays of a checkpoint of ``sim`` now, with the time loop's ``loop`` state (JSON-able), each a copy
    (the writer thread writes them while the run goes on). The probes' samples must be in their logs first
    (flush_probe_samples)."""
    solver = sim.solver
    arrays: dict[str, np.ndarray] = {}
    for group in _groups(solver):
        arrays.update(group.copy_out())
    meta = {
        "format": FORMAT,
        "sph_taichi": __version__,
        "config": scene_to_dict(sim.scene),
        "stage_index": sim.stage_index,
        "solver": {k: getattr(solver, k) for k in SOLVER_ATTRS},
        "sim": {"limit_counts": sim.limit_counts, "dt": sim.dt, "dt_set": sim.dt_set, "limit": sim.limit,
                "events": sim.events, "initial": sim.initial,
                "carried": {k: np.asarray(v).tolist() for k, v in sim._carried.items()}},
        "loop": loop,
    }
    if sim.stage_index > 0:
        for k, a in sim.stage_particles.items():
            arrays[f"built/{k}"] = a
    if sim.probes is not None:
        for i, p in enumerate(sim.probes.probes):
            if p.flushed != len(p.samples):
                raise RuntimeError(f"probe {p.spec.name}: samples not in the log before the checkpoint")
            for k in PROBE_SUMS:
                arrays[f"probe/{i}/{k}"] = getattr(p, k).copy()  # Probe.add adds to them in place
        meta["probes"] = [{"count": p.count, "samples": len(p.samples)} for p in sim.probes.probes]
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    return arrays


def write(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Write atomically: a reader sees the old checkpoint or the new one, never part of one."""
    path = Path(path)
    with replacing(path, path.with_name(path.name + ".part")) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, **arrays)
        fh.flush()
        os.fsync(fh.fileno())


def read(path: Path) -> tuple[dict, dict[str, np.ndarray]]:
    """(meta, arrays) of a checkpoint file; ValueError if it is not one this version wrote."""
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        meta = json.loads(arrays.pop("meta").tobytes().decode())
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:
        why = "not an .npz archive" if "pickle" in str(exc) else str(exc)  # numpy's word for any other file
        raise ValueError(f"{path} is not a readable checkpoint ({why})") from None
    if meta.get("format") != FORMAT:
        raise ValueError(f"{path} has checkpoint format {meta.get('format')}, this version reads {FORMAT}")
    return meta, arrays


def restore(sim, meta: dict, arrays: dict[str, np.ndarray], folder: Path) -> None:
    """Put a checkpoint's state into ``sim``, built for the same scene and stage; the probes' samples come from
    their logs in ``folder``, cut back to the checkpoint's count (records appended after it go)."""
    solver = sim.solver
    groups = _groups(solver)
    names = {n for g in groups for n in g.names}
    stored = {k for k in arrays if k.startswith("field/")}
    def label(k):  # field/state.rho -> state.rho, field/prm/h -> prm.h
        return k[len("field/"):].replace("/", ".")

    if stored != names:
        raise ValueError(f"the checkpoint's fields do not match this build (missing "
                         f"{sorted(map(label, names - stored))}, extra {sorted(map(label, stored - names))})")
    for g in groups:
        for k in g.names:
            if np.shape(arrays[k]) != g.entry_shape():
                raise ValueError(f"field {label(k)}: shape {np.shape(arrays[k])} in the checkpoint, "
                                 f"{g.entry_shape()} here")
    for g in groups:
        g.copy_in(arrays)
    for k, v in meta["solver"].items():
        setattr(solver, k, v)
    s = meta["sim"]
    sim.limit_counts = dict(s["limit_counts"])
    sim.dt, sim.limit, sim.events, sim.initial = s["dt"], s["limit"], list(s["events"]), dict(s["initial"])
    sim.dt_set = s.get("dt_set", sim.dt)  # a checkpoint from before it was kept: the step taken
    sim._carried = {k: (np.asarray(v, int) if isinstance(v, list) else v) for k, v in s["carried"].items()}
    if sim.probes is not None:
        logs = []
        for i, p in enumerate(sim.probes.probes):
            n = int(meta["probes"][i]["samples"])
            width = 1 + len(p.points) * (p.dim + 3)  # t, then u, rho, sigma and sigma_wall at each point
            path = _probe_log(folder, i)
            records = np.fromfile(path, dtype="<f8") if path.is_file() else np.zeros(0)
            if records.size < n * width:
                raise ValueError(f"{path} holds {records.size // width} samples of probe {p.spec.name}, the "
                                 f"checkpoint {n}")
            logs.append((p, path, records[: n * width].reshape(n, width), n * width * 8))
        for i, (p, path, records, size) in enumerate(logs):
            p.times = records[:, 0].tolist()
            p.samples = list(records[:, 1:].reshape(len(records), len(p.points), p.dim + 3))
            p.flushed = len(p.samples)
            if path.is_file():
                os.truncate(path, size)
            for k in PROBE_SUMS:
                setattr(p, k, arrays[f"probe/{i}/{k}"].copy())
            p.count = int(meta["probes"][i]["count"])


def built_particles(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray] | None:
    """The particle set the checkpoint's stage was built from (None for the first stage)."""
    keys = [k for k in arrays if k.startswith("built/")]
    return {k.split("/", 1)[1]: arrays[k] for k in keys} or None

"""Frames as VTK PolyData point clouds (.vtp, written with PyVista) and the ParaView
series file (.pvd) that lists them with their times.

PyVista is imported when the first frame is written, so the solver runs where it is not
installed (frames off).
"""
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from .logs import replacing


def _pyvista():
    try:
        import pyvista
    except ImportError as exc:  # pragma: no cover - depends on the machine
        raise RuntimeError("writing frames needs pyvista (pip install pyvista), or set output.frames: false") \
            from exc
    return pyvista


def frame_arrays(snap: dict, masses: np.ndarray, fields, dim: int) -> tuple[np.ndarray, dict]:
    """Snapshot (numpy) -> 3D points and the contract's point arrays."""
    n = len(snap["x"])
    points = np.zeros((n, 3), dtype=np.float32 if snap["x"].dtype == np.float32 else np.float64)
    points[:, :dim] = snap["x"]
    data = {}
    for name in fields:
        if name == "velocity":
            v = np.zeros((n, 3), dtype=points.dtype)
            v[:, :dim] = snap["v"]
            data["velocity"] = v
        elif name == "pressure":
            data["pressure"] = snap["p"]
        elif name == "density":
            data["density"] = snap["rho"]
        elif name == "mass":
            data["mass"] = masses[snap["phase"].astype(np.int64)].astype(points.dtype)
        elif name == "phase":
            data["phase"] = snap["phase"].astype(np.int32)
        elif name == "kind":
            data["kind"] = snap["kind"].astype(np.int32)
        elif name == "id":
            data["id"] = snap["id"].astype(np.int32)
        else:
            data[name] = snap[name]
    return points, data


def write_vtp(path: Path, points: np.ndarray, data: dict, compress: bool = True) -> None:
    pv = _pyvista()
    cloud = pv.PolyData(points)
    for name, values in data.items():
        cloud.point_data[name] = values
    with replacing(path, Path(str(path) + ".part.vtp")) as tmp:
        cloud.save(str(tmp), binary=True, compression="zlib" if compress else None)


def write_pvd(path: Path, entries: list[tuple[float, str]]) -> None:
    """A ParaView collection of (time, relative file) entries, replaced atomically."""
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
             "  <Collection>"]
    for t, rel in entries:
        # the shortest decimal that reads back as the same double: a frame's time as the run had it
        lines.append(f'    <DataSet timestep="{float(t)!r}" group="" part="0" file={quoteattr(rel)}/>')
    lines += ["  </Collection>", "</VTKFile>", ""]
    with replacing(path, Path(str(path) + ".part")) as tmp:
        tmp.write_text("\n".join(lines))


def read_frame(path) -> dict:
    """A frame back as numpy arrays (points and point data), for tests, scripts and the renderer."""
    pv = _pyvista()
    mesh = pv.read(str(path))
    out = {"points": np.asarray(mesh.points)}
    for name in mesh.point_data.keys():
        out[name] = np.asarray(mesh.point_data[name])
    return out


def read_pvd(path) -> list[tuple[float, Path]]:
    import xml.etree.ElementTree as ET

    root = ET.parse(path).getroot()
    base = Path(path).parent
    return [(float(d.get("timestep")), base / d.get("file")) for d in root.iter("DataSet")]

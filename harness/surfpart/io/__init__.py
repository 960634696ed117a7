"""Atom files: the point formats SPH tools write, read into checked float32
arrays, and written back.

    d = read_points("frames/atoms_0007.bgeo")  # {"positions": (N, 3) float32,
                                               #  "velocities": (N, 3) float32 or None,
                                               #  "ids": (N,) int64 or None}
    write_points("out.vtk", x, v, ids)          # the format from the suffix

Formats (dispatch on the extension, case-insensitive), each in its module:

* ``.npy`` / ``.npz``  NumPy arrays (numpy_files)
* ``.ply``   ascii and binary PLY through plyfile (ply)
* ``.vtk``   legacy VTK, ASCII or BINARY, UNSTRUCTURED_GRID or POLYDATA,
  VTK 5.1 cells, point data in VECTORS / SCALARS / FIELD (vtk_legacy, the
  project's parser: why not meshio is said there)
* ``.vtu``   VTK XML UnstructuredGrid through meshio (vtu)
* ``.bgeo``  Houdini / partio classic BGEO 5, gzip or plain (bgeo)
* ``.xyz``   splashsurf's raw float32 triplets (xyz)

Velocities are the arrays named velocity / velocities / vel / v, ids the
ones named id / ids / index / particle_id (case ignored). Anything
malformed - a wrong header, a truncated body, a count that does not match
the header, a NaN or infinity, a wrong shape, repeated ids - raises
AtomFileError (a ValueError) whose message starts with the file name and
says what is wrong. Values are returned as float32; a double that does not
fit float32 becomes infinite and is rejected like any infinity.
"""
import os

from .bgeo import read_bgeo, write_bgeo
from .common import AtomFileError
from .numpy_files import read_npy, read_npz, write_npz
from .ply import read_ply, write_ply
from .vtk_legacy import read_vtk, write_vtk
from .vtu import read_vtu
from .xyz import read_xyz, write_xyz

__all__ = ["AtomFileError", "read_points", "write_points", "write_ply", "write_vtk", "write_bgeo",
           "write_xyz", "write_npz", "SUFFIXES", "WRITABLE"]

SUFFIXES = (".npy", ".npz", ".ply", ".vtk", ".vtu", ".bgeo", ".xyz")
WRITABLE = (".npz", ".ply", ".vtk", ".bgeo", ".xyz")

_BYTES = {".ply": read_ply, ".vtk": read_vtk, ".bgeo": read_bgeo, ".xyz": read_xyz}
_PATH = {".npy": read_npy, ".npz": read_npz, ".vtu": read_vtu}


def read_points(path):
    """{"positions", "velocities", "ids"} of an atom file (see the module
    docstring). Raises AtomFileError."""
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in SUFFIXES:
        raise AtomFileError(path, f"unknown extension {ext or '(none)'!r}; readable: {', '.join(SUFFIXES)}")
    if not os.path.isfile(path):
        raise AtomFileError(path, "no such file" if not os.path.exists(path) else "not a regular file")
    try:
        if ext in _PATH:
            return _PATH[ext](path)
        with open(path, "rb") as f:
            data = f.read()
        return _BYTES[ext](path, data)
    except AtomFileError:
        raise
    except OSError as exc:
        raise AtomFileError(path, f"cannot read: {exc.strerror or exc}") from exc


def write_points(path, positions, velocities=None, ids=None, binary=True):
    """Writes atoms in the format of path's suffix (WRITABLE); .xyz keeps
    the positions only. ValueError for a wrong shape or suffix (nothing is
    written then)."""
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext == ".vtk":
        write_vtk(path, positions, velocities, binary=binary, ids=ids)
    elif ext == ".ply":
        write_ply(path, positions, velocities, binary=binary, ids=ids)
    elif ext == ".bgeo":
        write_bgeo(path, positions, velocities, ids)
    elif ext == ".npz":
        write_npz(path, positions, velocities, ids)
    elif ext == ".xyz":
        write_xyz(path, positions)
    else:
        raise ValueError(f"{path}: cannot write {ext or '(no suffix)'!r} files; writable: {', '.join(WRITABLE)}")

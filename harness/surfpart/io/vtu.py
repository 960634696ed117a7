"""VTU atom files (VTK's XML UnstructuredGrid: ascii, base64 or raw
appended data, zlib / lz4 / lzma compressed) through meshio (pinned in
requirements.txt), with the project's checks around it: the point-data
array named velocity (common.VELOCITY_NAMES) is the velocity, the one named
id (common.ID_NAMES) the ids; finiteness and shapes as for every reader.

meshio.vtu.read is called, not meshio.read: the latter prints and ends the
process (sys.exit) on a file it cannot read.
"""
import warnings

import meshio
import meshio.vtu
import numpy as np

from .common import AtomFileError, finish, is_id, is_velocity


def read_vtu(path):
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            mesh = meshio.vtu.read(path)
    except MemoryError:
        raise AtomFileError(path, "not a readable VTU file: its arrays do not fit in memory") from None
    except Exception as exc:   # meshio.ReadError, XML parse errors, zlib, base64, reshape errors
        raise AtomFileError(path, f"not a readable VTU file: {type(exc).__name__}: {exc}") from None
    x = np.asarray(mesh.points)
    if x.ndim != 2 or x.shape[1] not in (2, 3):
        raise AtomFileError(path, f"VTU points have shape {x.shape}, expected (N, 3)")
    if x.shape[1] == 2:
        raise AtomFileError(path, "VTU points are 2-D; atoms need x, y and z")
    n = len(x)
    v = ids = None
    for name, a in mesh.point_data.items():
        a = np.asarray(a)
        if v is None and is_velocity(name):
            if a.shape != (n, 3):
                raise AtomFileError(path, f"point data {name!r} has shape {a.shape}, a velocity needs ({n}, 3)")
            v = a
        elif ids is None and is_id(name):
            ids = a
    return finish(path, x.astype(np.float64, copy=False), v, ids)

"""What every atom-file reader shares: the error, the names of velocity and
id arrays, and the checks a reader's result passes before it is returned
(shape, finiteness, float32; ids integral and unique)."""
import numpy as np

POSITION_KEYS = ("positions", "x", "pos")
VELOCITY_KEYS = ("velocities", "v", "vel")
ID_KEYS = ("ids", "id")
# Array names (case ignored) that the readers take as velocities and as
# particle ids: SPlisHSPlasH writes "velocity" and "id", splashsurf's test
# data "velocity" and "index", Houdini "v" and "id".
VELOCITY_NAMES = ("velocity", "velocities", "vel", "v")
ID_NAMES = ("id", "ids", "index", "particle_id", "particleid")
PLY_VELOCITY_PROPS = (("vx", "vy", "vz"), ("velocity_x", "velocity_y", "velocity_z"),
                      ("vel_x", "vel_y", "vel_z"), ("v_x", "v_y", "v_z"))
MAX_ID = 2 ** 53        # ids travel as int64 but are compared after a float64 read in VTU files


class AtomFileError(ValueError):
    """An atom file that cannot be read: missing, malformed, truncated, a
    count that disagrees with its header, non-finite values, a wrong shape.
    str(exc) starts with the file name."""

    def __init__(self, path, problem):
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


def is_velocity(name):
    return str(name).lower() in VELOCITY_NAMES


def is_id(name):
    return str(name).lower() in ID_NAMES


def finish(path, positions, velocities=None, ids=None):
    """The reader's result, checked: {"positions": (N, 3) float32,
    "velocities": (N, 3) float32 or None, "ids": (N,) int64 or None}."""
    with np.errstate(over="ignore", invalid="ignore"):
        x = np.ascontiguousarray(positions, dtype=np.float32)
    if x.ndim != 2 or x.shape[1] != 3:
        raise AtomFileError(path, f"positions have shape {x.shape}, expected (N, 3)")
    check_finite(path, x, "position")
    v = None
    if velocities is not None:
        with np.errstate(over="ignore", invalid="ignore"):
            v = np.ascontiguousarray(velocities, dtype=np.float32)
        if v.shape != x.shape:
            raise AtomFileError(path, f"velocities have shape {v.shape}, positions {x.shape}")
        check_finite(path, v, "velocity")
    return {"positions": x, "velocities": v, "ids": None if ids is None else check_ids(path, ids, len(x))}


def check_finite(path, a, what):
    ok = np.isfinite(a).all(axis=1)
    if not ok.all():
        i = int(np.flatnonzero(~ok)[0])
        raise AtomFileError(path, f"{what} {i} = {a[i].tolist()} is not finite "
                                  f"({int((~ok).sum())} non-finite of {len(a)}; a double beyond "
                                  f"float32 range also reads as inf)")


def check_ids(path, ids, n):
    """Particle ids: n integral values in [0, 2^53], unique (they match atoms
    between frames, so a repeated id is an error naming both atoms)."""
    a = np.asarray(ids)
    if a.ndim == 2 and a.shape[1] == 1:
        a = a[:, 0]
    if a.shape != (n,):
        raise AtomFileError(path, f"ids have shape {a.shape}, expected ({n},)")
    if a.dtype.kind not in "iuf":
        raise AtomFileError(path, f"ids have dtype {a.dtype}, expected integers")
    if a.dtype.kind == "f":
        bad = ~np.isfinite(a) | (a != np.round(a)) | (a < 0) | (a > MAX_ID)
    else:
        bad = (a < 0) | (a.astype(np.float64) > MAX_ID)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise AtomFileError(path, f"id {i} = {a[i].item()!r}: must be an integer in [0, 2^53]")
    out = a.astype(np.int64)
    order = np.argsort(out, kind="stable")
    same = np.flatnonzero(out[order][1:] == out[order][:-1])
    if len(same):
        i, j = sorted((int(order[same[0]]), int(order[same[0] + 1])))
        raise AtomFileError(path, f"ids are not unique: atoms {i} and {j} both have id {int(out[i])}")
    return np.ascontiguousarray(out)


def real_array(path, a, what):
    if not isinstance(a, np.ndarray):
        raise AtomFileError(path, f"{what}: not an array (a damaged .npy member?)")
    if a.dtype.kind not in "fiub":
        raise AtomFileError(path, f"{what} has dtype {a.dtype}, expected a real number type")
    if a.dtype.kind == "b":
        raise AtomFileError(path, f"{what} has dtype bool, expected numbers")
    return a


def is_number(b):
    try:
        float(b)
        return True
    except ValueError:
        return False


def writable(path, positions, velocities=None, ids=None):
    """The arrays a writer is given, checked (ValueError naming the file)."""
    x = np.ascontiguousarray(positions, dtype=np.float32)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"{path}: positions have shape {x.shape}, expected (N, 3)")
    v = None
    if velocities is not None:
        v = np.ascontiguousarray(velocities, dtype=np.float32)
        if v.shape != x.shape:
            raise ValueError(f"{path}: velocities have shape {v.shape}, positions {x.shape}")
    i = None
    if ids is not None:
        i = np.ascontiguousarray(ids, dtype=np.int64)
        if i.shape != (len(x),):
            raise ValueError(f"{path}: ids have shape {i.shape}, expected ({len(x)},)")
    return x, v, i


def ascii_rows(a, per_line=None):
    """Rows of float32 values as text, '%.9g' (exact for float32)."""
    a = np.asarray(a, dtype=np.float32)
    if a.size == 0:
        return b""
    if per_line is not None:
        a = a.reshape(-1, per_line)
    fmt = " ".join(["%.9g"] * a.shape[1]) + "\n"
    return "".join(fmt % tuple(row) for row in a.astype(np.float64).tolist()).encode("ascii")

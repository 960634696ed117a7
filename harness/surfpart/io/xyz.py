"""splashsurf's raw .xyz particle files: float32 x y z triplets, nothing
else (no header, no velocities), in the byte order of the machine that
wrote them (splashsurf reads them with f32::from_ne_bytes); little-endian
here, as on every machine splashsurf is built for."""
import numpy as np

from .common import AtomFileError, finish, writable


def read_xyz(path, data):
    if len(data) % 12:
        raise AtomFileError(path, f"truncated: {len(data)} bytes is not a whole number of float32 "
                                  f"triplets: {len(data) // 12} points and {len(data) % 12} bytes of "
                                  f"a partial one")
    return finish(path, np.frombuffer(data, "<f4").reshape(-1, 3))


def write_xyz(path, positions):
    x, _, _ = writable(path, positions)
    with open(path, "wb") as f:
        f.write(np.ascontiguousarray(x, dtype="<f4").tobytes())

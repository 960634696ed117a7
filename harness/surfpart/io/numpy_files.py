"""NumPy atom files: .npy (an (N, 3) or (N, >=3) real array, the first three
columns the positions) and .npz (arrays named positions / x / pos,
velocities / v / vel and ids / id; without a position name, the first
(N, 3) array of the archive)."""
from pathlib import Path

import numpy as np

from .common import (ID_KEYS, POSITION_KEYS, VELOCITY_KEYS, AtomFileError, finish, real_array,
                     writable)


def read_npy(path):
    # The header first: its shape must fit the file, so a damaged header
    # claiming 10^12 rows is an error here and not an 11 TiB allocation.
    try:
        with open(path, "rb") as f:
            version = np.lib.format.read_magic(f)
            read = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                    else np.lib.format.read_array_header_2_0)
            shape, _, dtype = read(f)
            need = int(np.prod(shape, dtype=np.float64)) * np.dtype(dtype).itemsize
            have = Path(path).stat().st_size - f.tell()
    except Exception as exc:   # bad magic, unbalanced or unparsable header
        raise AtomFileError(path, f"not a readable .npy array: {exc}") from exc
    if need > have:
        raise AtomFileError(path, f"truncated .npy file: header says shape {shape} "
                                  f"({need} bytes), file holds {have}")
    try:
        a = np.load(path, allow_pickle=False)
    except EOFError as exc:
        raise AtomFileError(path, f"truncated .npy file: {exc}") from exc
    except Exception as exc:   # pickled object arrays, bad headers, zip signatures
        raise AtomFileError(path, f"not a readable .npy array: {exc}") from exc
    if not isinstance(a, np.ndarray):
        raise AtomFileError(path, "not a .npy array")
    real_array(path, a, "the array")
    if a.ndim != 2 or a.shape[1] < 3:
        raise AtomFileError(path, f"array has shape {a.shape}, expected (N, 3) or (N, >=3)")
    return finish(path, a[:, :3])


def read_npz(path):
    try:
        z = np.load(path, allow_pickle=False)
    except Exception as exc:   # ValueError, EOFError, OSError, zipfile.BadZipFile
        raise AtomFileError(path, f"not a readable .npz archive: {exc}") from exc
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise AtomFileError(path, "not a .npz archive (a plain .npy array under a .npz name?)")
    with z:
        names = list(z.files)
        try:
            pkey = next((k for k in POSITION_KEYS if k in names), None)
            vkey = next((k for k in VELOCITY_KEYS if k in names), None)
            x = None
            if pkey is None:
                for k in names:
                    a = z[k]
                    if a.ndim == 2 and a.shape[1] == 3 and a.dtype.kind in "fiu":
                        pkey, x = k, a
                        break
            if pkey is None:
                raise AtomFileError(path, f"no positions: no array named {' / '.join(POSITION_KEYS)} "
                                          f"and no (N, 3) array among {names}")
            if x is None:
                x = z[pkey]
            v = z[vkey] if vkey is not None else None
            ikey = next((k for k in ID_KEYS if k in names), None)
            ids = z[ikey] if ikey is not None else None
        except AtomFileError:
            raise
        except Exception as exc:   # zipfile.BadZipFile, zlib.error, a damaged member
            raise AtomFileError(path, f"damaged .npz archive: {exc}") from exc
    real_array(path, x, f"array {pkey!r}")
    if x.ndim != 2 or x.shape[1] != 3:
        raise AtomFileError(path, f"array {pkey!r} has shape {x.shape}, expected (N, 3)")
    if v is not None:
        real_array(path, v, f"array {vkey!r}")
        if v.shape != x.shape:
            raise AtomFileError(path, f"array {vkey!r} has shape {v.shape}, positions {pkey!r} {x.shape}")
    if ids is not None and not isinstance(ids, np.ndarray):
        raise AtomFileError(path, f"array {ikey!r}: not an array (a damaged .npy member?)")
    return finish(path, x, v, ids)


def write_npz(path, positions, velocities=None, ids=None):
    """positions (and velocities, ids) as an uncompressed .npz archive."""
    x, v, i = writable(path, positions, velocities, ids)
    arrays = {"positions": x}
    if v is not None:
        arrays["velocities"] = v
    if i is not None:
        arrays["ids"] = i
    with open(path, "wb") as f:
        np.savez(f, **arrays)

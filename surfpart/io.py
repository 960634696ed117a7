"""Atom-file readers and writers: the point formats SPlisHSPlasH and
splashsurf users exchange.

    d = read_points("frames/atoms_0007.ply")   # {"positions": (N, 3) float32,
                                               #  "velocities": (N, 3) float32 or None}
    write_ply("out.ply", x, v)                 # binary little endian by default
    write_vtk("out.vtk", x, v, binary=True)    # legacy VTK, big endian

Formats (dispatch on the extension, case-insensitive):

* ``.npy``  an (N, 3) or (N, >=3) real array; the first three columns are
  the positions.
* ``.npz``  the array named ``positions`` (or ``x`` / ``pos``) and
  ``velocities`` (or ``v`` / ``vel``); without such a name, the first (N, 3)
  array in the archive.
* ``.ply``  ascii, binary_little_endian or binary_big_endian; the element
  ``vertex`` with scalar properties x y z of any PLY type and optionally
  vx vy vz (or velocity_x ..., vel_x ..., v_x ...). Other properties and
  elements are skipped; reading stops after the vertex element when later
  elements follow (faces of a mesh).
* ``.vtk``  legacy VTK ("# vtk DataFile Version x.x"), ASCII or BINARY (big
  endian, as the legacy format prescribes), DATASET UNSTRUCTURED_GRID or
  POLYDATA, POINTS n <type>; optional POINT_DATA with a VECTORS, SCALARS
  (3 components) or FIELD array named velocity / velocities / vel / v (case
  ignored).

Anything malformed - a wrong header, a truncated body, a count that does
not match the header, a NaN or infinity, a wrong shape - raises
AtomFileError (a ValueError) whose message starts with the file name and
says what is wrong. Values are returned as float32; a double that does not
fit float32 becomes infinite and is rejected like any infinity.
"""
import os
import re

import numpy as np
from pathlib import Path

__all__ = ["AtomFileError", "read_points", "write_ply", "write_vtk", "SUFFIXES"]

SUFFIXES = (".npy", ".npz", ".ply", ".vtk")

POSITION_KEYS = ("positions", "x", "pos")
VELOCITY_KEYS = ("velocities", "v", "vel")
VELOCITY_NAMES = ("velocity", "velocities", "vel", "v")          # VTK arrays, case ignored
PLY_VELOCITY_PROPS = (("vx", "vy", "vz"), ("velocity_x", "velocity_y", "velocity_z"),
                      ("vel_x", "vel_y", "vel_z"), ("v_x", "v_y", "v_z"))


class AtomFileError(ValueError):
    """An atom file that cannot be read: missing, malformed, truncated, a
    count that disagrees with its header, non-finite values, a wrong shape.
    str(exc) starts with the file name."""

    def __init__(self, path, problem):
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


# ---------------------------------------------------------------- common

def _finish(path, positions, velocities=None):
    """Checks shape and finiteness, converts to contiguous float32."""
    with np.errstate(over="ignore", invalid="ignore"):
        x = np.ascontiguousarray(positions, dtype=np.float32)
    if x.ndim != 2 or x.shape[1] != 3:
        raise AtomFileError(path, f"positions have shape {x.shape}, expected (N, 3)")
    _check_finite(path, x, "position")
    v = None
    if velocities is not None:
        with np.errstate(over="ignore", invalid="ignore"):
            v = np.ascontiguousarray(velocities, dtype=np.float32)
        if v.shape != x.shape:
            raise AtomFileError(path, f"velocities have shape {v.shape}, positions {x.shape}")
        _check_finite(path, v, "velocity")
    return {"positions": x, "velocities": v}


def _check_finite(path, a, what):
    ok = np.isfinite(a).all(axis=1)
    if not ok.all():
        i = int(np.flatnonzero(~ok)[0])
        raise AtomFileError(path, f"{what} {i} = {a[i].tolist()} is not finite "
                                  f"({int((~ok).sum())} non-finite of {len(a)}; a double beyond "
                                  f"float32 range also reads as inf)")


def _real_array(path, a, what):
    if not isinstance(a, np.ndarray):
        raise AtomFileError(path, f"{what}: not an array (a damaged .npy member?)")
    if a.dtype.kind not in "fiub":
        raise AtomFileError(path, f"{what} has dtype {a.dtype}, expected a real number type")
    if a.dtype.kind == "b":
        raise AtomFileError(path, f"{what} has dtype bool, expected numbers")
    return a


def read_points(path):
    """{"positions": (N, 3) float32, "velocities": (N, 3) float32 or None}
    from a .npy, .npz, .ply or .vtk file. Raises AtomFileError."""
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in SUFFIXES:
        raise AtomFileError(path, f"unknown extension {ext or '(none)'!r}; readable: {', '.join(SUFFIXES)}")
    if not os.path.isfile(path):
        raise AtomFileError(path, "no such file" if not os.path.exists(path) else "not a regular file")
    try:
        if ext == ".npy":
            return _read_npy(path)
        if ext == ".npz":
            return _read_npz(path)
        with open(path, "rb") as f:
            data = f.read()
        if ext == ".ply":
            return _read_ply(path, data)
        return _read_vtk(path, data)
    except AtomFileError:
        raise
    except OSError as exc:
        raise AtomFileError(path, f"cannot read: {exc.strerror or exc}") from exc


# ---------------------------------------------------------------- numpy

def _read_npy(path):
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
    _real_array(path, a, "the array")
    if a.ndim != 2 or a.shape[1] < 3:
        raise AtomFileError(path, f"array has shape {a.shape}, expected (N, 3) or (N, >=3)")
    return _finish(path, a[:, :3])


def _read_npz(path):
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
        except AtomFileError:
            raise
        except Exception as exc:   # zipfile.BadZipFile, zlib.error, a damaged member
            raise AtomFileError(path, f"damaged .npz archive: {exc}") from exc
    _real_array(path, x, f"array {pkey!r}")
    if x.ndim != 2 or x.shape[1] != 3:
        raise AtomFileError(path, f"array {pkey!r} has shape {x.shape}, expected (N, 3)")
    if v is not None:
        _real_array(path, v, f"array {vkey!r}")
        if v.shape != x.shape:
            raise AtomFileError(path, f"array {vkey!r} has shape {v.shape}, positions {pkey!r} {x.shape}")
    return _finish(path, x, v)


# ---------------------------------------------------------------- PLY

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}
_PLY_FORMATS = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}


class _PlyElement:
    def __init__(self, name, count, line):
        self.name, self.count, self.line = name, count, line
        self.props = []        # (name, type) or (name, ("list", count_type, item_type))

    @property
    def has_list(self):
        return any(isinstance(t, tuple) for _, t in self.props)

    def dtype(self, order):
        return np.dtype([(n, order + t) for n, t in self.props])


def _ply_header(path, data):
    if not data.startswith(b"ply"):
        raise AtomFileError(path, "not a PLY file: it does not start with 'ply'")
    end = re.search(rb"end_header[ \t]*\r?\n", data)
    if end is None:
        # a header that ends at EOF without its newline: allow it only when there is nothing after
        if re.search(rb"end_header[ \t]*\Z", data) is None:
            raise AtomFileError(path, "PLY header has no 'end_header' line")
        body_start = len(data)
        header = data
    else:
        body_start = end.end()
        header = data[:end.start()]
    try:
        text = header.decode("ascii")
    except UnicodeDecodeError:
        raise AtomFileError(path, "PLY header is not ASCII text") from None
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    if lines[0].strip() != "ply":
        raise AtomFileError(path, f"PLY line 1 is {lines[0].strip()!r}, expected 'ply'")
    fmt, elements = None, []
    for lineno, raw in enumerate(lines[1:], start=2):
        tok = raw.split()
        if not tok or tok[0] in ("comment", "obj_info"):
            continue
        kw = tok[0]
        if kw == "format":
            if len(tok) != 3 or tok[1] not in _PLY_FORMATS:
                raise AtomFileError(path, f"PLY line {lineno}: format {' '.join(tok[1:])!r}: expected "
                                          f"ascii, binary_little_endian or binary_big_endian with a version")
            fmt = tok[1]
        elif kw == "element":
            if len(tok) != 3:
                raise AtomFileError(path, f"PLY line {lineno}: {raw.strip()!r}: expected 'element NAME COUNT'")
            try:
                n = int(tok[2])
            except ValueError:
                n = -1
            if n < 0:
                raise AtomFileError(path, f"PLY line {lineno}: element {tok[1]} count {tok[2]!r} "
                                          f"is not a non-negative integer")
            elements.append(_PlyElement(tok[1], n, lineno))
        elif kw == "property":
            if not elements:
                raise AtomFileError(path, f"PLY line {lineno}: property before any element")
            el = elements[-1]
            if len(tok) == 5 and tok[1] == "list":
                ct, it = tok[2], tok[3]
                for t in (ct, it):
                    if t not in _PLY_TYPES:
                        raise AtomFileError(path, f"PLY line {lineno}: unknown property type {t!r}")
                if _PLY_TYPES[ct][0] == "f":
                    raise AtomFileError(path, f"PLY line {lineno}: list count type {ct!r} is not an integer type")
                el.props.append((tok[4], ("list", _PLY_TYPES[ct], _PLY_TYPES[it])))
            elif len(tok) == 3:
                if tok[1] not in _PLY_TYPES:
                    raise AtomFileError(path, f"PLY line {lineno}: unknown property type {tok[1]!r}")
                el.props.append((tok[2], _PLY_TYPES[tok[1]]))
            else:
                raise AtomFileError(path, f"PLY line {lineno}: {raw.strip()!r}: expected "
                                          f"'property TYPE NAME' or 'property list CTYPE ITYPE NAME'")
        else:
            raise AtomFileError(path, f"PLY line {lineno}: unknown header keyword {kw!r}")
    if fmt is None:
        raise AtomFileError(path, "PLY header has no 'format' line")
    names = [e.name for e in elements]
    if "vertex" not in names:
        raise AtomFileError(path, f"PLY file has no 'vertex' element (elements: {names or 'none'})")
    for e in elements:
        seen = set()
        for n, _ in e.props:
            if n in seen:
                raise AtomFileError(path, f"PLY element {e.name}: property {n!r} appears twice")
            seen.add(n)
    return fmt, elements, body_start


def _ply_vertex_fields(path, el):
    props = {n: t for n, t in el.props}
    for c in "xyz":
        if c not in props:
            raise AtomFileError(path, f"PLY element vertex has no property {c!r} "
                                      f"(properties: {[n for n, _ in el.props]})")
        if isinstance(props[c], tuple):
            raise AtomFileError(path, f"PLY vertex property {c!r} is a list, expected a scalar")
    vel = None
    for names in PLY_VELOCITY_PROPS:
        present = [n in props for n in names]
        if all(present):
            if any(isinstance(props[n], tuple) for n in names):
                raise AtomFileError(path, f"PLY vertex velocity properties {names} must be scalars")
            vel = names
            break
        if any(present):
            raise AtomFileError(path, f"PLY vertex has {[n for n in names if n in props]} but not all "
                                      f"of {list(names)}")
    return ("x", "y", "z"), vel


def _ply_skip_binary(path, data, pos, el, order):
    """Offset after the records of a binary element with list properties."""
    for r in range(el.count):
        for name, t in el.props:
            if isinstance(t, tuple):
                cdt = np.dtype(order + t[1])
                if pos + cdt.itemsize > len(data):
                    raise AtomFileError(path, f"truncated: element {el.name} record {r} of {el.count} "
                                              f"ends the file")
                n = int(np.frombuffer(data, cdt, 1, pos)[0])
                if n < 0:
                    raise AtomFileError(path, f"element {el.name} record {r}: list {name!r} has "
                                              f"negative length {n}")
                pos += cdt.itemsize + n * np.dtype(t[2]).itemsize
            else:
                pos += np.dtype(t).itemsize
        if pos > len(data):
            raise AtomFileError(path, f"truncated: element {el.name} record {r} of {el.count} "
                                      f"runs past the end of the file")
    return pos


def _read_ply(path, data):
    fmt, elements, pos = _ply_header(path, data)
    order = _PLY_FORMATS[fmt]
    vi = next(i for i, e in enumerate(elements) if e.name == "vertex")
    vertex = elements[vi]
    xyz, vel = _ply_vertex_fields(path, vertex)
    if vertex.has_list:
        raise AtomFileError(path, "PLY element vertex has list properties; only scalar properties "
                                  "are supported for vertices")
    last = vi == len(elements) - 1 or all(e.count == 0 for e in elements[vi + 1:])

    if order is not None:   # binary
        for e in elements[:vi]:
            if e.has_list:
                pos = _ply_skip_binary(path, data, pos, e, order)
            else:
                size = e.dtype(order).itemsize * e.count
                if pos + size > len(data):
                    raise AtomFileError(path, f"truncated: header says {e.count} {e.name} elements "
                                              f"({size} bytes) before the vertices, file holds "
                                              f"{len(data) - pos} bytes")
                pos += size
        dt = vertex.dtype(order)
        avail = len(data) - pos
        need = dt.itemsize * vertex.count
        if avail < need:
            raise AtomFileError(path, f"truncated: header says {vertex.count} vertices, file holds "
                                      f"{avail // dt.itemsize}"
                                      + (f" and {avail % dt.itemsize} bytes of a partial one"
                                         if avail % dt.itemsize else ""))
        if last and avail > need:
            extra = avail - need
            raise AtomFileError(path, f"count mismatch: header says {vertex.count} vertices, file holds "
                                      f"{avail // dt.itemsize}" + (f" and {avail % dt.itemsize} more bytes"
                                                                  if avail % dt.itemsize else "")
                                      + f" ({extra} bytes after the last vertex)")
        rec = np.frombuffer(data, dt, vertex.count, pos)
    else:   # ascii
        tokens = data[pos:].split()
        t = 0
        for e in elements[:vi]:
            t = _ply_skip_ascii(path, tokens, t, e)
        nprop = len(vertex.props)
        avail = len(tokens) - t
        need = nprop * vertex.count
        if avail < need:
            raise AtomFileError(path, f"truncated: header says {vertex.count} vertices, file holds "
                                      f"{avail // nprop}" + (f" and {avail % nprop} values of a partial one"
                                                             if avail % nprop else ""))
        if last and avail > need:
            raise AtomFileError(path, f"count mismatch: header says {vertex.count} vertices, file holds "
                                      f"{avail // nprop}" + (f" and {avail % nprop} more values"
                                                             if avail % nprop else ""))
        block = tokens[t:t + need]
        rec = {}
        cols = {n: i for i, (n, _) in enumerate(vertex.props)}
        wanted = list(xyz) + (list(vel) if vel else [])
        try:
            table = np.array(block, dtype=np.float64).reshape(vertex.count, nprop) if need else \
                np.zeros((0, nprop))
        except ValueError:
            bad = next(b for b in block if not _is_number(b))
            raise AtomFileError(path, f"vertex data holds {bad.decode('ascii', 'replace')!r}, "
                                      f"which is not a number") from None
        for n in wanted:
            rec[n] = table[:, cols[n]]
    x = np.stack([np.asarray(rec[c], dtype=np.float64) for c in xyz], axis=1)
    v = np.stack([np.asarray(rec[c], dtype=np.float64) for c in vel], axis=1) if vel else None
    return _finish(path, x, v)


def _is_number(b):
    try:
        float(b)
        return True
    except ValueError:
        return False


def _ply_skip_ascii(path, tokens, t, el):
    if not el.has_list:
        t += len(el.props) * el.count
        if t > len(tokens):
            raise AtomFileError(path, f"truncated: header says {el.count} {el.name} elements before "
                                      f"the vertices, the file ends inside them")
        return t
    for r in range(el.count):
        for name, ty in el.props:
            if t >= len(tokens):
                raise AtomFileError(path, f"truncated: element {el.name} record {r} of {el.count} "
                                          f"ends the file")
            if isinstance(ty, tuple):
                try:
                    n = int(tokens[t])
                except ValueError:
                    raise AtomFileError(path, f"element {el.name} record {r}: list length "
                                              f"{tokens[t]!r} is not an integer") from None
                t += 1 + n
            else:
                t += 1
    if t > len(tokens):
        raise AtomFileError(path, f"truncated: element {el.name} runs past the end of the file")
    return t


def write_ply(path, positions, velocities=None, binary=True):
    """A PLY point cloud: element vertex with float x y z (and vx vy vz).
    binary: binary_little_endian (default) or ascii with 9 significant
    digits, which round-trips float32 exactly."""
    x, v = _writable(path, positions, velocities)
    names = ["x", "y", "z"] + (["vx", "vy", "vz"] if v is not None else [])
    cols = np.hstack([x, v]) if v is not None else x
    head = ["ply", f"format {'binary_little_endian' if binary else 'ascii'} 1.0",
            "comment written by surfpart.io.write_ply", f"element vertex {len(x)}"]
    head += [f"property float {n}" for n in names]
    head.append("end_header")
    with open(path, "wb") as f:
        f.write(("\n".join(head) + "\n").encode("ascii"))
        if binary:
            f.write(np.ascontiguousarray(cols, dtype="<f4").tobytes())
        else:
            f.write(_ascii_rows(cols))


def _writable(path, positions, velocities):
    x = np.ascontiguousarray(positions, dtype=np.float32)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"{path}: positions have shape {x.shape}, expected (N, 3)")
    v = None
    if velocities is not None:
        v = np.ascontiguousarray(velocities, dtype=np.float32)
        if v.shape != x.shape:
            raise ValueError(f"{path}: velocities have shape {v.shape}, positions {x.shape}")
    return x, v


def _ascii_rows(a, per_line=None):
    """Rows of float32 values as text, '%.9g' (exact for float32)."""
    a = np.asarray(a, dtype=np.float32)
    if a.size == 0:
        return b""
    if per_line is not None:
        a = a.reshape(-1, per_line)
    fmt = " ".join(["%.9g"] * a.shape[1]) + "\n"
    return "".join(fmt % tuple(row) for row in a.astype(np.float64).tolist()).encode("ascii")


# ---------------------------------------------------------------- legacy VTK

_VTK_TYPES = {
    "bit": None, "unsigned_char": "u1", "char": "i1", "unsigned_short": "u2", "short": "i2",
    "unsigned_int": "u4", "int": "i4", "unsigned_long": "u8", "long": "i8",
    "float": "f4", "double": "f8", "vtktypeint8": "i1", "vtktypeuint8": "u1",
    "vtktypeint16": "i2", "vtktypeuint16": "u2", "vtktypeint32": "i4", "vtktypeuint32": "u4",
    "vtktypeint64": "i8", "vtktypeuint64": "u8", "vtkidtype": "i8", "vtktypefloat32": "f4",
    "vtktypefloat64": "f8",
}


class _VtkCursor:
    """Reads keyword lines and data blocks (ASCII tokens or big-endian
    binary) from a legacy VTK body."""

    def __init__(self, path, data, pos, binary):
        self.path, self.data, self.pos, self.binary = path, data, pos, binary
        self.last = None       # the last data block read, for messages

    def block(self, count, vtype, what, per=1, noun="values"):
        """count values of VTK type vtype (float64 / int64); per values make
        one of noun (for messages: 'header says 60 points, file holds 50')."""
        self.last = what
        self._per, self._noun = per, noun
        return self._block(count, vtype, what)

    def line(self):
        """The next non-blank line (str) or None at EOF."""
        d, n = self.data, len(self.data)
        while True:
            while self.pos < n and d[self.pos] in b" \t\r\n":
                self.pos += 1
            if self.pos >= n:
                return None
            end = d.find(b"\n", self.pos)
            end = n if end < 0 else end
            raw = d[self.pos:end].rstrip(b"\r")
            at = self.pos
            self.pos = min(end + 1, n)
            if not raw[:1].isalpha() or any(c < 32 and c != 9 or c > 126 for c in raw):
                if self.last:
                    raise AtomFileError(self.path, f"count mismatch: {self.last}: the data does not end where "
                                                   f"its count says (byte {at} holds {raw[:24]!r}, not a "
                                                   f"keyword line)")
                raise AtomFileError(self.path, f"malformed: expected a keyword line at byte {at}, "
                                               f"found {raw[:24]!r}")
            return raw.decode("ascii").strip()

    def keyword(self, word):
        """If the next line starts with word, consume and return it; else
        None and nothing is consumed (safe in front of binary data)."""
        p, d, n = self.pos, self.data, len(self.data)
        while p < n and d[p] in b" \t\r\n":
            p += 1
        w = word.encode("ascii")
        head = d[p:p + len(w) + 1]
        if head[:len(w)].upper() != w or (len(head) > len(w) and head[len(w):] not in (b" ", b"\t", b"\r", b"\n")):
            return None
        self.pos = p
        return self.line()

    def _block(self, count, vtype, what):
        if vtype == "bit":
            raise AtomFileError(self.path, f"{what}: data type 'bit' is not supported")
        dt = np.dtype(">" + _VTK_TYPES[vtype]) if self.binary else None
        if self.binary:
            need = dt.itemsize * count
            avail = len(self.data) - self.pos
            if avail < need:
                return self._short(what, count, avail // dt.itemsize)
            a = np.frombuffer(self.data, dt, count, self.pos)
            self.pos += need
            return a
        isfloat = _VTK_TYPES[vtype][0] == "f"
        conv = float if isfloat else int
        out = []
        d, n = self.data, len(self.data)
        while len(out) < count:
            while self.pos < n and d[self.pos] in b" \t\r\n":
                self.pos += 1
            if self.pos >= n:
                return self._short(what, count, len(out))
            end = self.pos
            while end < n and d[end] not in b" \t\r\n":
                end += 1
            tok = d[self.pos:end]
            try:
                out.append(conv(tok))      # float() takes nan / inf: _finish rejects them
            except ValueError:
                if tok[:1].isalpha() and not _is_number(tok):
                    # a keyword: the block is shorter than its header says
                    return self._short(what, count, len(out))
                kind = "a number" if isfloat or not _is_number(tok) else "an integer"
                raise AtomFileError(self.path, f"{what}: {tok.decode('ascii', 'replace')!r} is "
                                               f"not {kind}") from None
            self.pos = end
        return np.array(out, dtype=np.float64 if isfloat else np.int64)

    def _short(self, what, count, got):
        p, noun = self._per, self._noun
        raise AtomFileError(self.path, f"truncated: {what}: header says {count // p} {noun}, file holds "
                                       f"{got // p}" + (f" and {got % p} values of a partial one" if got % p else ""))


def _vtk_int(path, s, what):
    try:
        v = int(s)
    except ValueError:
        raise AtomFileError(path, f"{what} {s!r} is not an integer") from None
    if v < 0:
        raise AtomFileError(path, f"{what} {v} is negative")
    return v


def _vtk_type(path, s, what):
    t = s.lower()
    if t not in _VTK_TYPES:
        raise AtomFileError(path, f"{what}: unknown data type {s!r}")
    return t


def _read_vtk(path, data):
    # header: 4 lines (version, title, ASCII|BINARY, DATASET)
    lines, pos = [], 0
    for _ in range(3):
        end = data.find(b"\n", pos)
        if end < 0:
            raise AtomFileError(path, "truncated legacy VTK header (fewer than 4 lines)")
        lines.append(data[pos:end])
        pos = end + 1
    first = lines[0].decode("ascii", "replace").strip()
    m = re.match(r"#\s*vtk\s+DataFile\s+Version\s+(\d+)\.(\d+)\s*$", first, re.IGNORECASE)
    if not m:
        raise AtomFileError(path, f"not a legacy VTK file: line 1 is {first[:60]!r}, expected "
                                  f"'# vtk DataFile Version x.x'")
    mode = lines[2].decode("ascii", "replace").strip().upper()
    if mode not in ("ASCII", "BINARY"):
        raise AtomFileError(path, f"line 3 is {mode[:40]!r}, expected ASCII or BINARY")
    cur = _VtkCursor(path, data, pos, mode == "BINARY")
    ds = cur.line()
    if ds is None:
        raise AtomFileError(path, "truncated: no DATASET line")
    tok = ds.split()
    if len(tok) != 2 or tok[0].upper() != "DATASET":
        raise AtomFileError(path, f"line 4 is {ds[:60]!r}, expected 'DATASET UNSTRUCTURED_GRID' or "
                                  f"'DATASET POLYDATA'")
    if tok[1].upper() not in ("UNSTRUCTURED_GRID", "POLYDATA"):
        raise AtomFileError(path, f"DATASET {tok[1]}: only UNSTRUCTURED_GRID and POLYDATA are read")

    points = npoints = None
    velocity = None
    section = None          # None | "point" | "cell"
    section_n = 0
    while True:
        ln = cur.line()
        if ln is None:
            break
        tok = ln.split()
        kw = tok[0].upper()
        if kw == "POINTS":
            if len(tok) != 3:
                raise AtomFileError(path, f"{ln!r}: expected 'POINTS n float|double'")
            if points is not None:
                raise AtomFileError(path, "POINTS appears twice")
            npoints = _vtk_int(path, tok[1], "POINTS count")
            t = _vtk_type(path, tok[2], "POINTS")
            points = cur.block(3 * npoints, t, f"POINTS {npoints} {t}", 3, "points").reshape(npoints, 3)
        elif kw == "METADATA":
            _vtk_skip_metadata(cur)
        elif kw == "FIELD" and section is None:
            _vtk_field(path, cur, tok, None)     # dataset-level field data
        elif kw in ("CELLS", "VERTICES", "LINES", "POLYGONS", "TRIANGLE_STRIPS"):
            if len(tok) != 3:
                raise AtomFileError(path, f"{ln!r}: expected '{kw} n size'")
            n = _vtk_int(path, tok[1], f"{kw} count")
            size = _vtk_int(path, tok[2], f"{kw} size")
            nxt = cur.keyword("OFFSETS")
            if nxt is not None:       # VTK 5.1 layout
                ot = _vtk_type(path, nxt.split()[1], "OFFSETS") if len(nxt.split()) > 1 else "vtktypeint64"
                cur.block(n, ot, f"{kw} OFFSETS {n}")
                c = cur.line()
                if c is None or c.split()[0].upper() != "CONNECTIVITY":
                    raise AtomFileError(path, f"{kw}: OFFSETS without CONNECTIVITY")
                ct = _vtk_type(path, c.split()[1], "CONNECTIVITY") if len(c.split()) > 1 else "vtktypeint64"
                cur.block(size, ct, f"{kw} CONNECTIVITY {size}")
            else:
                cur.block(size, "int", f"{kw} {n} {size}")
        elif kw == "CELL_TYPES":
            n = _vtk_int(path, tok[1] if len(tok) > 1 else "", "CELL_TYPES count")
            cur.block(n, "int", f"CELL_TYPES {n}")
        elif kw in ("POINT_DATA", "CELL_DATA"):
            if len(tok) != 2:
                raise AtomFileError(path, f"{ln!r}: expected '{kw} n'")
            section = "point" if kw == "POINT_DATA" else "cell"
            section_n = _vtk_int(path, tok[1], f"{kw} count")
            if section == "point":
                if points is None:
                    raise AtomFileError(path, "POINT_DATA before POINTS")
                if section_n != npoints:
                    raise AtomFileError(path, f"count mismatch: POINT_DATA {section_n}, POINTS {npoints}")
        elif kw in ("SCALARS", "VECTORS", "NORMALS", "TENSORS", "TEXTURE_COORDINATES", "COLOR_SCALARS",
                    "LOOKUP_TABLE", "FIELD"):
            if section is None:
                raise AtomFileError(path, f"{kw} outside POINT_DATA / CELL_DATA")
            got = _vtk_attribute(path, cur, tok, section_n)
            if got is not None and section == "point" and velocity is None:
                velocity = got
        else:
            raise AtomFileError(path, f"unexpected line {ln[:60]!r}")
    if points is None:
        raise AtomFileError(path, "no POINTS section")
    return _finish(path, points, velocity)


def _vtk_skip_metadata(cur):
    """METADATA blocks (VTK >= 4.2 writers) end at a blank line."""
    d, n = cur.data, len(cur.data)
    while cur.pos < n:
        end = d.find(b"\n", cur.pos)
        end = n if end < 0 else end
        raw = d[cur.pos:end].strip()
        cur.pos = min(end + 1, n)
        if not raw:
            return


def _is_velocity(name):
    return name.lower() in VELOCITY_NAMES


def _vtk_attribute(path, cur, tok, n):
    """Reads one attribute; returns an (n, 3) array if it is a velocity."""
    kw = tok[0].upper()
    if kw == "SCALARS":
        if len(tok) not in (3, 4):
            raise AtomFileError(path, f"{' '.join(tok)!r}: expected 'SCALARS name type [ncomp]'")
        t = _vtk_type(path, tok[2], f"SCALARS {tok[1]}")
        nc = _vtk_int(path, tok[3], "SCALARS components") if len(tok) == 4 else 1
        cur.keyword("LOOKUP_TABLE")      # optional for some writers
        a = cur.block(n * nc, t, f"SCALARS {tok[1]} ({n} x {nc})")
        if nc == 3 and _is_velocity(tok[1]):
            return a.reshape(n, 3)
        return None
    if kw in ("VECTORS", "NORMALS"):
        if len(tok) != 3:
            raise AtomFileError(path, f"{' '.join(tok)!r}: expected '{kw} name type'")
        t = _vtk_type(path, tok[2], f"{kw} {tok[1]}")
        a = cur.block(3 * n, t, f"{kw} {tok[1]} ({n} x 3)")
        return a.reshape(n, 3) if kw == "VECTORS" and _is_velocity(tok[1]) else None
    if kw == "TENSORS":
        t = _vtk_type(path, tok[2] if len(tok) > 2 else "", f"TENSORS")
        cur.block(9 * n, t, f"TENSORS {tok[1]}")
        return None
    if kw == "TEXTURE_COORDINATES":
        if len(tok) != 4:
            raise AtomFileError(path, f"{' '.join(tok)!r}: expected 'TEXTURE_COORDINATES name dim type'")
        dim = _vtk_int(path, tok[2], "TEXTURE_COORDINATES dim")
        cur.block(dim * n, _vtk_type(path, tok[3], "TEXTURE_COORDINATES"), f"TEXTURE_COORDINATES {tok[1]}")
        return None
    if kw == "COLOR_SCALARS":
        nv = _vtk_int(path, tok[2] if len(tok) > 2 else "", "COLOR_SCALARS nValues")
        cur.block(nv * n, "unsigned_char" if cur.binary else "float", f"COLOR_SCALARS {tok[1]}")
        return None
    if kw == "LOOKUP_TABLE":
        size = _vtk_int(path, tok[2] if len(tok) > 2 else "", "LOOKUP_TABLE size")
        cur.block(4 * size, "unsigned_char" if cur.binary else "float", f"LOOKUP_TABLE {tok[1]}")
        return None
    return _vtk_field(path, cur, tok, n)


def _vtk_field(path, cur, tok, n):
    if len(tok) != 3:
        raise AtomFileError(path, f"{' '.join(tok)!r}: expected 'FIELD name numArrays'")
    k = _vtk_int(path, tok[2], "FIELD numArrays")
    found = None
    for _ in range(k):
        ln = cur.line()
        if ln is None:
            raise AtomFileError(path, f"truncated: FIELD {tok[1]} declares {k} arrays")
        at = ln.split()
        if at[0].upper() == "METADATA":
            _vtk_skip_metadata(cur)
            ln = cur.line()
            if ln is None:
                raise AtomFileError(path, f"truncated: FIELD {tok[1]} declares {k} arrays")
            at = ln.split()
        if len(at) != 4:
            raise AtomFileError(path, f"FIELD array line {ln[:60]!r}: expected 'name ncomp ntuples type'")
        nc = _vtk_int(path, at[1], f"FIELD array {at[0]} components")
        nt = _vtk_int(path, at[2], f"FIELD array {at[0]} tuples")
        a = cur.block(nc * nt, _vtk_type(path, at[3], f"FIELD array {at[0]}"),
                      f"FIELD array {at[0]} ({nt} x {nc})")
        if n is not None and found is None and _is_velocity(at[0]):
            if nc != 3:
                raise AtomFileError(path, f"FIELD array {at[0]} has {nc} components, a velocity needs 3")
            if nt != n:
                raise AtomFileError(path, f"count mismatch: FIELD array {at[0]} has {nt} tuples, "
                                          f"POINT_DATA {n}")
            found = a.reshape(n, 3)
    return found


def write_vtk(path, positions, velocities=None, binary=False):
    """Legacy VTK 3.0 UNSTRUCTURED_GRID: POINTS n float, one VTK_VERTEX
    cell per point (so ParaView shows them), and POINT_DATA VECTORS velocity
    float. binary: BINARY big-endian (as the legacy format prescribes),
    else ASCII with 9 significant digits (exact for float32)."""
    x, v = _writable(path, positions, velocities)
    n = len(x)
    out = [b"# vtk DataFile Version 3.0\n", b"surfpart.io.write_vtk\n",
           b"BINARY\n" if binary else b"ASCII\n", b"DATASET UNSTRUCTURED_GRID\n",
           f"POINTS {n} float\n".encode("ascii")]

    def floats(a):
        return (np.ascontiguousarray(a, dtype=">f4").tobytes() + b"\n") if binary else _ascii_rows(a)

    def ints(a, per):
        a = np.asarray(a, dtype=np.int64).reshape(-1, per)
        if binary:
            return a.astype(">i4").tobytes() + b"\n"
        return "".join(" ".join(map(str, r)) + "\n" for r in a.tolist()).encode("ascii")

    out.append(floats(x))
    cells = np.stack([np.ones(n, np.int64), np.arange(n, dtype=np.int64)], axis=1)
    out.append(f"CELLS {n} {2 * n}\n".encode("ascii"))
    out.append(ints(cells, 2) if n else b"")
    out.append(f"CELL_TYPES {n}\n".encode("ascii"))
    out.append(ints(np.ones(n, np.int64), 1) if n else b"")
    if v is not None:
        out.append(f"POINT_DATA {n}\nVECTORS velocity float\n".encode("ascii"))
        out.append(floats(v))
    with open(path, "wb") as f:
        f.write(b"".join(out))

"""Legacy VTK atom files ("# vtk DataFile Version x.x"), read and written
by the project's own parser.

Read: ASCII or BINARY (big endian, as the legacy format prescribes), DATASET
UNSTRUCTURED_GRID or POLYDATA, POINTS n <type>, the VTK 5.1 cell layout
(OFFSETS / CONNECTIVITY); optional POINT_DATA with a VECTORS, SCALARS (3
components) or FIELD array named velocity / velocities / vel / v, and a
SCALARS or FIELD array named id (common.ID_NAMES; case ignored).

Why not meshio: meshio 5.3.5, the pinned version,
rejects legacy POLYDATA (DualSPHysics writes it), fails with an
AssertionError on VTK 5.1 files with blank lines between sections (as
ParaView writes them, e.g. splashsurf's data/cube_8_particles.vtk), and its
meshio.read() ends the process (sys.exit) on a file it cannot read. It
reads VTU (io/vtu.py) and serves the tests as an independent reader of the
legacy files it does read (tests/lib/test_io.py).
"""
import re

import numpy as np

from .common import AtomFileError, ascii_rows, finish, is_id, is_number, is_velocity, writable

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
                if tok[:1].isalpha() and not is_number(tok):
                    # a keyword: the block is shorter than its header says
                    return self._short(what, count, len(out))
                kind = "a number" if isfloat or not is_number(tok) else "an integer"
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


def read_vtk(path, data):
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
    velocity = ids = None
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
            if section == "point":
                velocity = velocity if velocity is not None else got.get("velocity")
                ids = ids if ids is not None else got.get("id")
        else:
            raise AtomFileError(path, f"unexpected line {ln[:60]!r}")
    if points is None:
        raise AtomFileError(path, "no POINTS section")
    return finish(path, points, velocity, ids)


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


def _vtk_attribute(path, cur, tok, n):
    """Reads one attribute; returns {"velocity": (n, 3)} or {"id": (n,)}
    for the arrays so named, else {}."""
    kw = tok[0].upper()
    if kw == "SCALARS":
        if len(tok) not in (3, 4):
            raise AtomFileError(path, f"{' '.join(tok)!r}: expected 'SCALARS name type [ncomp]'")
        t = _vtk_type(path, tok[2], f"SCALARS {tok[1]}")
        nc = _vtk_int(path, tok[3], "SCALARS components") if len(tok) == 4 else 1
        cur.keyword("LOOKUP_TABLE")      # optional for some writers
        a = cur.block(n * nc, t, f"SCALARS {tok[1]} ({n} x {nc})")
        if nc == 3 and is_velocity(tok[1]):
            return {"velocity": a.reshape(n, 3)}
        if nc == 1 and is_id(tok[1]):
            return {"id": a}
        return {}
    if kw in ("VECTORS", "NORMALS"):
        if len(tok) != 3:
            raise AtomFileError(path, f"{' '.join(tok)!r}: expected '{kw} name type'")
        t = _vtk_type(path, tok[2], f"{kw} {tok[1]}")
        a = cur.block(3 * n, t, f"{kw} {tok[1]} ({n} x 3)")
        return {"velocity": a.reshape(n, 3)} if kw == "VECTORS" and is_velocity(tok[1]) else {}
    if kw == "TENSORS":
        t = _vtk_type(path, tok[2] if len(tok) > 2 else "", f"TENSORS")
        cur.block(9 * n, t, f"TENSORS {tok[1]}")
        return {}
    if kw == "TEXTURE_COORDINATES":
        if len(tok) != 4:
            raise AtomFileError(path, f"{' '.join(tok)!r}: expected 'TEXTURE_COORDINATES name dim type'")
        dim = _vtk_int(path, tok[2], "TEXTURE_COORDINATES dim")
        cur.block(dim * n, _vtk_type(path, tok[3], "TEXTURE_COORDINATES"), f"TEXTURE_COORDINATES {tok[1]}")
        return {}
    if kw == "COLOR_SCALARS":
        nv = _vtk_int(path, tok[2] if len(tok) > 2 else "", "COLOR_SCALARS nValues")
        cur.block(nv * n, "unsigned_char" if cur.binary else "float", f"COLOR_SCALARS {tok[1]}")
        return {}
    if kw == "LOOKUP_TABLE":
        size = _vtk_int(path, tok[2] if len(tok) > 2 else "", "LOOKUP_TABLE size")
        cur.block(4 * size, "unsigned_char" if cur.binary else "float", f"LOOKUP_TABLE {tok[1]}")
        return {}
    return _vtk_field(path, cur, tok, n)


def _vtk_field(path, cur, tok, n):
    if len(tok) != 3:
        raise AtomFileError(path, f"{' '.join(tok)!r}: expected 'FIELD name numArrays'")
    k = _vtk_int(path, tok[2], "FIELD numArrays")
    found = {}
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
        kind = "velocity" if is_velocity(at[0]) else "id" if is_id(at[0]) else None
        if n is not None and kind is not None and kind not in found:
            need = 3 if kind == "velocity" else 1
            if nc != need:
                raise AtomFileError(path, f"FIELD array {at[0]} has {nc} components, a{'' if need == 3 else 'n'} "
                                          f"{kind} needs {need}")
            if nt != n:
                raise AtomFileError(path, f"count mismatch: FIELD array {at[0]} has {nt} tuples, "
                                          f"POINT_DATA {n}")
            found[kind] = a.reshape(n, 3) if need == 3 else a
    return found


def write_vtk(path, positions, velocities=None, binary=False, ids=None):
    """Legacy VTK 3.0 UNSTRUCTURED_GRID: POINTS n float, one VTK_VERTEX
    cell per point (so ParaView shows them), and POINT_DATA VECTORS velocity
    float and SCALARS id int. binary: BINARY big-endian (as the legacy
    format prescribes), else ASCII with 9 significant digits (exact for
    float32)."""
    x, v, i = writable(path, positions, velocities, ids)
    n = len(x)
    out = [b"# vtk DataFile Version 3.0\n", b"surfpart.io.write_vtk\n",
           b"BINARY\n" if binary else b"ASCII\n", b"DATASET UNSTRUCTURED_GRID\n",
           f"POINTS {n} float\n".encode("ascii")]

    def floats(a):
        return (np.ascontiguousarray(a, dtype=">f4").tobytes() + b"\n") if binary else ascii_rows(a)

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
    if v is not None or i is not None:
        out.append(f"POINT_DATA {n}\n".encode("ascii"))
    if v is not None:
        out.append(b"VECTORS velocity float\n")
        out.append(floats(v))
    if i is not None:
        if i.size and (i.min() < 0 or i.max() >= 2 ** 31):
            raise ValueError(f"{path}: ids must be in [0, 2^31) for a VTK int array")
        out.append(b"SCALARS id int 1\nLOOKUP_TABLE default\n")
        out.append(ints(i, 1) if n else b"")
    with open(path, "wb") as f:
        f.write(b"".join(out))

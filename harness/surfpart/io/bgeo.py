"""BGEO atom files: Houdini's classic binary geometry, version 5, as partio
writes it (SPlisHSPlasH's default particle output), gzip-compressed or not.

No maintained reader on PyPI serves this Python: partio 1.0.0 ships wheels
for CPython 3.6-3.9 only, and the reader inside pysplashsurf (bgeo.py, from
the Blender sequence loader) misreads float and int attributes of more
than one component and rejects files with primitives. This reader is
tested against files partio and splashsurf wrote (tests/lib/test_io.py).

Layout (all big-endian, 32-bit words):
    "Bgeo" 'V' version(=5) nPoints nPrims nPointGroups nPrimGroups
    nPointAttrib nVertexAttrib nPrimAttrib nAttrib
    nPointAttrib definitions: u16 name length, name, u16 size, i32 type
        (0 float, 1 int, 5 vector: size default words; 4 indexed string:
        i32 count, then count u16-prefixed strings)
    nPoints records: x y z w, then each attribute's size words
    primitives, groups, detail attributes (not read), and 0x00 0xff at
    the end of a file with none of them.
The velocity is the attribute named v / velocity (common.VELOCITY_NAMES) of
3 float or vector components, the ids the int attribute named id.
"""
import gzip
import struct
import zlib

import numpy as np

from .common import AtomFileError, finish, is_id, is_velocity, writable

MAGIC = b"Bgeo"
TYPES = {0: "float", 1: "int", 4: "indexed string", 5: "vector"}
# Decompressed bytes a file may expand to (a 2^24-atom file with 16 words a
# record is 1 GiB): beyond it the file is rejected before it fills memory.
MAX_BYTES = 1 << 31


def _inflate(path, data):
    if data[:2] != b"\x1f\x8b":
        return data
    try:
        d = zlib.decompressobj(16 + zlib.MAX_WBITS)
        out = d.decompress(data, MAX_BYTES)
        if d.unconsumed_tail:
            raise AtomFileError(path, f"BGEO file inflates to more than {MAX_BYTES} bytes")
    except zlib.error as exc:
        raise AtomFileError(path, f"damaged gzip stream: {exc}") from None
    if not d.eof:
        raise AtomFileError(path, "truncated gzip stream: the compressed data ends early")
    return out


class _Reader:
    def __init__(self, path, data):
        self.path, self.data, self.pos = path, data, 0

    def take(self, n, what):
        if n < 0 or self.pos + n > len(self.data):
            raise AtomFileError(self.path, f"truncated: the file ends inside {what}")
        b = self.data[self.pos:self.pos + n]
        self.pos += n
        return b

    def ints(self, n, what):
        return struct.unpack(f">{n}i", self.take(4 * n, what))

    def u16(self, what):
        return struct.unpack(">H", self.take(2, what))[0]

    def string(self, what):
        return self.take(self.u16(what), what).decode("utf-8", "replace")


def read_bgeo(path, data):
    data = _inflate(path, data)
    r = _Reader(path, data)
    if data[:4] != MAGIC:
        if data[:4] == b"\x7fNSJ":
            raise AtomFileError(path, "a new-style (JSON) BGEO file: only classic BGEO version 5 is read "
                                      "(Houdini writes it as .bhclassic)")
        raise AtomFileError(path, f"not a BGEO file: it starts with {data[:4]!r}, expected b'Bgeo'")
    r.take(5, "the header")
    (version,) = r.ints(1, "the header")
    if version != 5:
        raise AtomFileError(path, f"BGEO version {version}: only version 5 is read")
    n, nprims, npgroups, nprgroups, nattr, nvattr, nprattr, ndetail = r.ints(8, "the header")
    for name, val in (("nPoints", n), ("nPointAttrib", nattr)):
        if val < 0:
            raise AtomFileError(path, f"BGEO header: {name} = {val} is negative")
    attrs, words = [], 4
    for k in range(nattr):
        what = f"point attribute {k} of {nattr}"
        name = r.string(what)
        size = r.u16(what)
        (kind,) = r.ints(1, what)
        if kind in (0, 1, 5):
            r.take(4 * size, what)                          # default values
        elif kind == 4:
            (count,) = r.ints(1, what)
            if count < 0:
                raise AtomFileError(path, f"BGEO point attribute {name!r}: {count} strings")
            for _ in range(count):
                r.string(what)
        else:
            raise AtomFileError(path, f"BGEO point attribute {name!r} has type {kind}: readable are "
                                      f"{', '.join(f'{c} ({t})' for c, t in TYPES.items())}")
        attrs.append((name, kind, size, words))
        words += size
    have = len(data) - r.pos
    need = 4 * words * n
    if need > have:
        raise AtomFileError(path, f"truncated: header says {n} points, file holds {have // (4 * words)}"
                                  + (f" and {have % (4 * words)} bytes of a partial one"
                                     if have % (4 * words) else ""))
    rec = np.frombuffer(data, ">i4", words * n, r.pos).reshape(n, words)
    r.pos += need
    if not (nprims or npgroups or nprgroups or nvattr or nprattr or ndetail):
        tail = data[r.pos:]
        if tail != b"\x00\xff":
            extra = len(tail) - 2
            if extra > 0 and extra % (4 * words) == 0 and tail[-2:] == b"\x00\xff":
                raise AtomFileError(path, f"count mismatch: header says {n} points, file holds "
                                          f"{n + extra // (4 * words)}")
            raise AtomFileError(path, f"BGEO file does not end with 0x00 0xff after its {n} points "
                                      f"({len(tail)} bytes follow)")
    x = rec[:, :3].view(">f4").astype(np.float64)
    v = ids = None
    for name, kind, size, at in attrs:
        cols = rec[:, at:at + size]
        if v is None and is_velocity(name) and kind in (0, 5) and size == 3:
            v = cols.view(">f4")
        elif ids is None and is_id(name) and kind == 1 and size == 1:
            ids = cols[:, 0].astype(np.int64)
    return finish(path, x, v, ids)


def write_bgeo(path, positions, velocities=None, ids=None, compress=True):
    """A classic BGEO 5 point file as partio writes one: position, then
    the vector attribute "v" and the int attribute "id" when given;
    gzip-compressed by default (partio's .bgeo)."""
    x, v, i = writable(path, positions, velocities, ids)
    n = len(x)
    attrs = []
    if v is not None:
        attrs.append(("v", 5, 3))
    if i is not None:
        if i.size and (i.min() < 0 or i.max() >= 2 ** 31):
            raise ValueError(f"{path}: ids must be in [0, 2^31) for a BGEO int attribute")
        attrs.append(("id", 1, 1))
    out = [MAGIC, b"V", struct.pack(">9i", 5, n, 0, 0, 0, len(attrs), 0, 0, 0)]
    for name, kind, size in attrs:
        b = name.encode("ascii")
        out.append(struct.pack(">H", len(b)) + b + struct.pack(">Hi", size, kind) + b"\0" * (4 * size))
    words = 4 + sum(s for _, _, s in attrs)
    rec = np.zeros((n, words), ">i4")
    f = rec.view(">f4")
    f[:, :3] = x
    f[:, 3] = 1.0
    col = 4
    if v is not None:
        f[:, col:col + 3] = v
        col += 3
    if i is not None:
        rec[:, col] = i
    out += [rec.tobytes(), b"\x00\xff"]
    body = b"".join(out)
    with open(path, "wb") as fh:
        fh.write(gzip.compress(body, mtime=0) if compress else body)

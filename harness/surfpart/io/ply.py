"""PLY atom files through plyfile (pinned in requirements.txt), with the
project's checks and messages around it.

Read: ascii, binary_little_endian or binary_big_endian; the element vertex
with scalar properties x y z of any PLY type, optionally vx vy vz (or
velocity_x ..., vel_x ..., v_x ...) and id. Other properties and elements
are skipped; elements after the vertex element (the faces of a mesh) are not
read. Before plyfile allocates anything, every element's count is checked
against the bytes the file holds, so a header that claims 10^12 vertices is
an error, not a 36 TiB allocation.

plyfile reads the header (PlyData._parse_header: plyfile has no public
header-only reader) and the elements up to the vertex element one by one
(PlyElement._read), the loop PlyData.read runs over all of them; both are
plyfile 1.1.5's, the pinned version.
"""
import io

import numpy as np
import plyfile

from .common import PLY_VELOCITY_PROPS, AtomFileError, finish, is_id, writable


def _header(path, data):
    if not data.startswith(b"ply"):
        raise AtomFileError(path, "not a PLY file: it does not start with 'ply'")
    stream = io.BytesIO(data)
    try:
        ply = plyfile.PlyData._parse_header(stream)
    except plyfile.PlyHeaderParseError as exc:
        raise AtomFileError(path, _header_problem(data, exc)) from None
    except (ValueError, TypeError) as exc:     # negative counts, repeated names, odd types
        raise AtomFileError(path, _header_problem(data, exc)) from None
    for e in ply.elements:
        if e.count < 0:
            raise AtomFileError(path, f"PLY element {e.name} count {e.count} is not a non-negative integer")
    return ply, stream.tell()


def _header_problem(data, exc):
    """plyfile's header message in the project's words (the tests name them)."""
    msg = str(exc)
    line = getattr(exc, "line", None)
    text = data[:4096].decode("ascii", "replace").replace("\r\n", "\n").split("\n")
    raw = text[line - 1].strip() if line and 0 < line <= len(text) else ""
    tok = raw.split()
    where = f"PLY line {line}: " if line else ""
    if "end_header" not in data.decode("ascii", "replace") or "early end-of-file" in msg:
        return "PLY header has no 'end_header' line"
    if tok[:1] == ["format"] or "format" in msg and "understand" in msg:
        return (f"{where}format {' '.join(tok[1:])!r}: expected ascii, binary_little_endian or "
                f"binary_big_endian with a version")
    if "expected one of {format" in msg:
        return "PLY header has no 'format' line"
    if "not in [" in msg or "field type" in msg:
        return f"{where}unknown property type in {raw!r}"
    if "negative" in msg or (tok[:1] == ["element"] and len(tok) == 3):
        return f"{where}element {tok[1] if len(tok) > 1 else '?'} count {tok[2] if len(tok) > 2 else '?'!r} " \
               f"is not a non-negative integer"
    if "same name" in msg:
        return f"PLY header: a property name appears twice ({msg})"
    return f"{where}{msg}" + (f" ({raw!r})" if raw else "")


def _min_bytes(el, text):
    """The fewest bytes a record of element el can take."""
    if text:
        return 2 * len(el.properties)            # one digit and a separator per value
    size = 0
    for p in el.properties:
        if isinstance(p, plyfile.PlyListProperty):
            size += np.dtype(p.len_dtype).itemsize
        else:
            size += np.dtype(p.val_dtype).itemsize
    return size


def _fixed_size(el):
    """Bytes per binary record, or None with list properties."""
    if any(isinstance(p, plyfile.PlyListProperty) for p in el.properties):
        return None
    return el.dtype().itemsize


def _vertex_fields(path, el):
    props = {p.name: p for p in el.properties}
    for c in "xyz":
        if c not in props:
            raise AtomFileError(path, f"PLY element vertex has no property {c!r} "
                                      f"(properties: {[p.name for p in el.properties]})")
        if isinstance(props[c], plyfile.PlyListProperty):
            raise AtomFileError(path, f"PLY vertex property {c!r} is a list, expected a scalar")
    vel = None
    for names in PLY_VELOCITY_PROPS:
        present = [n in props for n in names]
        if all(present):
            if any(isinstance(props[n], plyfile.PlyListProperty) for n in names):
                raise AtomFileError(path, f"PLY vertex velocity properties {names} must be scalars")
            vel = names
            break
        if any(present):
            raise AtomFileError(path, f"PLY vertex has {[n for n in names if n in props]} but not all "
                                      f"of {list(names)}")
    ident = next((p.name for p in el.properties if is_id(p.name)
                  and not isinstance(p, plyfile.PlyListProperty)), None)
    if any(isinstance(p, plyfile.PlyListProperty) for p in el.properties):
        raise AtomFileError(path, "PLY element vertex has list properties; only scalar properties "
                                  "are supported for vertices")
    return vel, ident


def read_ply(path, data):
    ply, body = _header(path, data)
    names = [e.name for e in ply.elements]
    if "vertex" not in names:
        raise AtomFileError(path, f"PLY file has no 'vertex' element (elements: {names or 'none'})")
    vi = names.index("vertex")
    vertex = ply.elements[vi]
    vel, ident = _vertex_fields(path, vertex)
    text = ply.text
    avail = len(data) - body
    need = sum(_min_bytes(e, text) * e.count for e in ply.elements[:vi + 1])
    rec = _fixed_size(vertex)
    prior = [_fixed_size(e) for e in ply.elements[:vi]]
    start = body + sum(s * e.count for s, e in zip(prior, ply.elements)) if None not in prior else None
    if need > avail:
        if not text and start is not None and start <= len(data):
            have = len(data) - start
            raise AtomFileError(path, _truncated(vertex.count, have // rec, have % rec, "bytes"))
        raise AtomFileError(path, f"truncated: the header's elements need at least {need} bytes, "
                                  f"the file holds {avail} after the header")
    # binary elements without lists are memory-mapped from the file (plyfile
    # reads the others record by record in Python)
    stream = open(path, "rb") if not text else io.BytesIO(data)
    stream.seek(body)
    src = io.TextIOWrapper(stream, "ascii", errors="replace", newline=None) if text else stream
    try:
        for el in ply.elements[:vi + 1]:
            el._read(src, text, ply.byte_order, mmap="c")
    except plyfile.PlyElementParseError as exc:
        raise AtomFileError(path, _element_problem(data, body, ply, vi, exc)) from None
    except (ValueError, TypeError, OverflowError, MemoryError) as exc:
        raise AtomFileError(path, f"PLY element data cannot be read: {exc}") from None
    finally:
        if not text:
            stream.close()
    last = vi == len(ply.elements) - 1 or all(e.count == 0 for e in ply.elements[vi + 1:])
    if last:
        _check_no_more(path, data, ply, vertex, src, text, rec, start)
    v = vertex.data
    x = np.stack([v[c].astype(np.float64) for c in "xyz"], axis=1)
    u = np.stack([v[c].astype(np.float64) for c in vel], axis=1) if vel else None
    return finish(path, x, u, v[ident] if ident else None)


def _truncated(count, have, partial, unit):
    return (f"truncated: header says {count} vertices, file holds {have}"
            + (f" and {partial} {unit} of a partial one" if partial else ""))


def _check_no_more(path, data, ply, vertex, src, text, rec, start):
    """Data after the last vertex of a file whose last element is vertex:
    its count is smaller than what the file holds."""
    n = vertex.count
    if text:
        rest = [ln for ln in src.read().split("\n") if ln.strip()]
        if rest:
            k = len(vertex.properties)
            extra = sum(len(ln.split()) for ln in rest)
            raise AtomFileError(path, f"count mismatch: header says {n} vertices, file holds "
                                      f"{n + extra // k}" + (f" and {extra % k} more values" if extra % k else ""))
        return
    if rec is None or start is None:
        return
    avail = len(data) - start
    if avail > n * rec:
        extra = avail - n * rec
        raise AtomFileError(path, f"count mismatch: header says {n} vertices, file holds {avail // rec}"
                                  + (f" and {avail % rec} more bytes" if avail % rec else "")
                                  + f" ({extra} bytes after the last vertex)")


def _element_problem(data, body, ply, vi, exc):
    el = exc.element
    name = el.name if el is not None else "?"
    row = exc.row
    if "early end-of-file" in str(exc):
        if name == "vertex":
            return _truncated(el.count, row if row is not None else 0, 0, "bytes")
        return f"truncated: element {name} record {row} of {el.count} ends the file"
    if "malformed input" in str(exc) and ply.text and exc.prop is not None:
        tok = _ascii_token(data, body, ply, vi, name, row, exc.prop.name)
        return f"{name} data holds {tok!r}, which is not a number (row {row}, property {exc.prop.name!r})"
    return f"PLY element {name} row {row}: {exc.message}"


def _ascii_token(data, body, ply, vi, name, row, prop):
    """The token plyfile could not read (ascii files: one record a line)."""
    lines = [ln for ln in data[body:].decode("ascii", "replace").replace("\r\n", "\n").split("\n")]
    before = sum(e.count for e in ply.elements[:[e.name for e in ply.elements].index(name)])
    try:
        toks = lines[before + row].split()
        return toks[[p.name for p in ply[name].properties].index(prop)]
    except (IndexError, ValueError):
        return "?"


def write_ply(path, positions, velocities=None, binary=True, ids=None):
    """A PLY point cloud through plyfile: element vertex with float x y z
    (and vx vy vz, int id). binary: binary_little_endian (default) or ascii,
    whose '%.18g' text round-trips float32 exactly."""
    x, v, i = writable(path, positions, velocities, ids)
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    if v is not None:
        fields += [("vx", "<f4"), ("vy", "<f4"), ("vz", "<f4")]
    if i is not None:
        if i.size and (i.min() < 0 or i.max() >= 2 ** 31):
            raise ValueError(f"{path}: ids must be in [0, 2^31) for a PLY int property")
        fields.append(("id", "<i4"))
    rec = np.empty(len(x), dtype=fields)
    for k, c in enumerate("xyz"):
        rec[c] = x[:, k]
        if v is not None:
            rec["v" + c] = v[:, k]
    if i is not None:
        rec["id"] = i
    el = plyfile.PlyElement.describe(rec, "vertex")
    plyfile.PlyData([el], text=not binary, byte_order="<",
                    comments=["written by surfpart.io.write_ply"]).write(str(path))

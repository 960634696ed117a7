"""The ctypes mirror (surfpart._lib) against csrc/surfpart.h: for every struct
the header defines, a Structure of the same size whose every field has the
C field's offset and size. The C side is measured by a small program
compiled from the header (sizeof, offsetof), so the mirror is checked
against the compiler, not against a list kept by hand. A field the mirror
names that C lacks fails to compile; one C has that the mirror lacks changes
the size (or, hidden in padding, shifts no mirrored offset and is harmless)."""
import ctypes as C
import os
import re
import shutil
import subprocess

import pytest

from surfpart import _lib
from surfpart.paths import HEADER


def c_name(cls):
    """ContextDesc -> sp_context_desc (the mirror's naming)."""
    return "sp_" + re.sub(r"(?<!^)(?=[A-Z])", "_", cls.__name__).lower()


def mirror_structs(module=_lib):
    return {c_name(v): v for v in vars(module).values()
            if isinstance(v, type) and issubclass(v, C.Structure) and v.__module__ == module.__name__}


def header_structs():
    """Structs with a body in the header (opaque handles have none)."""
    return set(re.findall(r"typedef\s+struct\s+(sp_\w+)\s*\{", HEADER.read_text()))


def c_layout(structs, workdir):
    """{struct: (size, {field: (offset, size)})} as the C compiler lays them out."""
    lines = ["#include <stddef.h>", "#include <stdio.h>", '#include "surfpart.h"', "int main(void) {"]
    for name, cls in structs.items():
        lines.append(f'    printf("S {name} %zu\\n", sizeof({name}));')
        for field, *_ in cls._fields_:
            lines.append(f'    printf("F {name} {field} %zu %zu\\n", offsetof({name}, {field}), '
                         f'sizeof((({name} *)0)->{field}));')
    lines += ["    return 0;", "}"]
    src = workdir / "layout.c"
    src.write_text("\n".join(lines) + "\n")
    exe = workdir / "layout"
    cc = os.environ.get("CC") or shutil.which("cc") or "cc"
    # the compiler and the probe are not under test: no sanitizer runtime preloaded (make test-asan)
    env = {k: v for k, v in os.environ.items() if k != "LD_PRELOAD"}
    build = subprocess.run([cc, "-std=c11", f"-I{HEADER.parent}", "-o", str(exe), str(src)],
                           capture_output=True, text=True, env=env)
    if build.returncode != 0:
        return None, build.stderr
    out = {}
    for line in subprocess.run([str(exe)], capture_output=True, text=True, check=True, env=env).stdout.splitlines():
        kind, name, *rest = line.split()
        if kind == "S":
            out[name] = (int(rest[0]), {})
        else:
            out[name][1][rest[0]] = (int(rest[1]), int(rest[2]))
    return out, ""


def mismatches(structs, workdir):
    """Every difference between the mirror `structs` and the header, as text."""
    layout, errors = c_layout(structs, workdir)
    if layout is None:
        return [f"the mirror names what the header lacks (compiler: {errors.strip()})"]
    found = []
    for name, cls in structs.items():
        size, fields = layout[name]
        if C.sizeof(cls) != size:
            found.append(f"{name}: sizeof {C.sizeof(cls)} in the mirror, {size} in C")
        for field, *_ in cls._fields_:
            d = getattr(cls, field)
            if (d.offset, d.size) != fields[field]:
                found.append(f"{name}.{field}: offset {d.offset} size {d.size} in the mirror, "
                             f"offset {fields[field][0]} size {fields[field][1]} in C")
    return found


def test_every_header_struct_is_mirrored():
    assert sorted(header_structs() - set(mirror_structs())) == []
    assert sorted(set(mirror_structs()) - header_structs()) == []


def test_mirror_matches_header(tmp_path):
    assert mismatches(mirror_structs(), tmp_path) == []


class _WrongOrder(C.Structure):
    """sp_raycast_desc with radius before centre: same size, wrong offsets."""
    _fields_ = [("radius", C.c_float), ("centre", C.c_float * 3), ("step", C.c_float)]


class _WrongType(C.Structure):
    """sp_raycast_info with ms as float: a wrong size."""
    _fields_ = [("step", C.c_float), ("max_steps", C.c_int), ("ms", C.c_float)]


class _WrongName(C.Structure):
    _fields_ = [("centre", C.c_float * 3), ("radius", C.c_float), ("stepsize", C.c_float)]


@pytest.fixture(params=[("sp_raycast_desc", _WrongOrder, "sp_raycast_desc.radius: offset 0"),
                        ("sp_raycast_info", _WrongType, "sp_raycast_info: sizeof 12 in the mirror, 16"),
                        ("sp_raycast_desc", _WrongName, "the mirror names what the header lacks")],
                ids=["order", "type", "name"])
def wrong_mirror(request):
    """A deliberately wrong mirror of one struct and the report it must give."""
    name, cls, expected = request.param
    return {name: cls}, expected


def test_wrong_mirror_is_caught(wrong_mirror, tmp_path):
    structs, expected = wrong_mirror
    found = mismatches(structs, tmp_path)
    assert any(expected in f for f in found), found

"""Property tests (Hypothesis) of the public C API through ctypes, with random
but typed arguments: texture sizes and formats, surface / hash / atoms /
neighbour descriptors with NaN, inf, negative, tiny and huge fields, atom
arrays with NaN / inf / huge values, counts 0 / 1 / 2^24, program file
names and defines.

Properties, for every example:
  * the library does not crash (a crash ends the pytest process);
  * a rejected input raises a surfpart.errors.SurfpartError subclass whose
    message is non-empty and is also what sp_last_error() says; a
    validation failure is never reported as SP_ERR_GL, and no GL error is
    left pending (ctx.check());
  * a NaN, an infinity or a negative value in a field that must be finite
    and positive is rejected;
  * an accepted surface keeps the invariants of surfpart_study.longrun after its
    steps (finite state, the Eq 36 speed bound); accepted atoms stay finite;
    an accepted hash returns atom indices in range.

Normal suite: a few derandomized examples per test (fast, reproducible).
SURFPART_FUZZ_SECONDS=600: every test of this file runs repeatedly with
fresh random examples until the file's budget (the seconds, split evenly
among its tests) is spent; execution counts are printed at the end of the
module (pytest -s) and written to $SURFPART_FUZZ_REPORT/test_fuzz_api.json
when that variable names a folder.

The bugs these properties found (docs/HARD_CASES.md, "Bugs found") are
fixed; no input region is exempted ("known bugs" below says how to exempt
one while a new finding waits for its fix).

Sizes are bounded where the library would accept them and then allocate a
lot (a 16384^2 texture is 4 GiB): such draws are skipped (`assume`), the
rejected extremes (2^24, 2^31 - 1, GL_MAX_TEXTURE_SIZE + 1) are kept.
"""
import ctypes as C
import math
import re
from collections import Counter

import numpy as np
from hypothesis import assume, given, note, strategies as st

from fuzzing import counts_reporter, fuzz_decorator, hypothesis_settings
from surfpart_study.reference import hash as hr
from surfpart import _lib
from surfpart import errors
from surfpart._lib import fptr
from surfpart_study.longrun import check_invariants, surface_params

N_FUZZ_TESTS = 7                     # the @fuzz tests below share the budget
COUNTS = Counter()                   # examples executed, per test and outcome
TWO24 = 1 << 24
I32_MAX = 2 ** 31 - 1

_SETTINGS = hypothesis_settings(200, 12, print_blob=True)


fuzz = fuzz_decorator(_SETTINGS, COUNTS, N_FUZZ_TESTS)
_report_counts = counts_reporter("test_fuzz_api", COUNTS)


# ---------------------------------------------------------------- strategies

NAN, INF = float("nan"), float("inf")


def f32(x):
    return float(np.float32(x))


SPECIAL_FLOATS = [0.0, -0.0, NAN, INF, -INF, 1e-45, 1e-40, 1e-30, 1e-6, 1e-3, 0.05, 0.5, 1.0, 1.5,
                  2.0, 3.0, 7.0, 8.0, 100.0, 1e4, 1e6, 1e7, 1e30, 3.4e38, -1.0, -1e30]


def wild_float(lo=None, hi=None):
    """Special values, any float32, and plausible magnitudes."""
    plausible = st.floats(min_value=f32(1e-3 if lo is None else lo),
                          max_value=f32(1e3 if hi is None else hi), width=32)
    return st.one_of(st.sampled_from(SPECIAL_FLOATS), st.floats(width=32), plausible, plausible)


SPECIAL_INTS = [0, -1, 1, 2, 3, 7, 15, 16, 17, 64, 255, 512, 4096, 16384, 16385, TWO24 - 1, TWO24,
                I32_MAX, -(2 ** 31)]
wild_int = st.one_of(st.sampled_from(SPECIAL_INTS), st.integers(-(2 ** 31), I32_MAX),
                     st.integers(-4, 70))


def finite_pos(x):
    return math.isfinite(x) and x > 0


@st.composite
def mostly_valid(draw, valid, wild, max_wild=3):
    """A dict of fields: each drawn from `valid` (plausible values), then up
    to max_wild of them replaced by a draw from `wild` (NaN, inf, negative,
    huge, ...): most examples get past validation, every field is attacked."""
    d = draw(st.fixed_dictionaries(valid))
    for k in draw(st.lists(st.sampled_from(sorted(wild)), max_size=max_wild, unique=True)):
        d[k] = draw(wild[k])
    return d


def rejected(rc):
    """The exception surfpart._lib raises for rc, with the properties every
    rejection must have."""
    assert rc in _lib.RESULT_NAMES and rc != 0, f"unknown result code {rc}"
    msg = (_lib.lib().sp_last_error() or b"").decode()
    assert msg, f"{_lib.RESULT_NAMES[rc]} without a message"
    try:
        _lib.raise_for(rc)
    except errors.SurfpartError as exc:
        assert str(exc) and msg in str(exc)
        assert exc.name == _lib.RESULT_NAMES[rc]
        return exc
    raise AssertionError("raise_for did not raise")


def no_gl_error(ctx):
    ctx.check("after a fuzz example")


# ---------------------------------------------------------------- known bugs
#
# The regions of the bugs these fuzzers found (docs/HARD_CASES.md, "Bugs
# found": BUG-SURF-RADIUS, -SCALE, EPS-UNDERFLOW, NB-SIGMA, NB-POINTSIZE,
# ATOMS-OVERFLOW, ATOMS-RHO, GRID-NAN, MESA-LINK) were skipped here by
# known_*_bug predicates until the fixes of commits bc50ccf and 591954f;
# the predicates are gone and every example is checked. A new finding gets
# a strict xfail test and, if it keeps the fuzzer from running, a predicate
# here that names it.


# ---------------------------------------------------------------- textures

@fuzz
@given(w=wild_int, h=wild_int, fmt=st.sampled_from([0, 1, 2, -1, 7, I32_MAX]), fill=wild_float())
def test_texture_create_any_size(ctx, w, h, fmt, fill):
    """sp_texture_create with any size and format: accepted exactly when
    1 <= w, h <= GL_MAX_TEXTURE_SIZE and the format is known; an accepted
    texture clears, uploads and reads back (RGBA32F exactly, RGBA8 clamped
    to 8 bits)."""
    mx = ctx.max_texture_size
    valid = 1 <= w <= mx and 1 <= h <= mx and fmt in (0, 1, 2)     # 2: RGBA8 (a display target)
    assume(not (valid and w * h > 1 << 18))
    out = C.c_void_p()
    rc = _lib.fn("sp_texture_create")(ctx.handle, w, h, fmt, C.byref(out))
    try:
        if rc:
            COUNTS["texture.rejected"] += 1
            exc = rejected(rc)
            assert not valid, f"valid {w}x{h} fmt {fmt} rejected: {exc}"
            if w < 1 or h < 1:
                assert isinstance(exc, errors.OutOfRangeError)
                assert ("width" if w < 1 else "height") in str(exc)
            elif w > mx or h > mx:
                assert isinstance(exc, errors.LimitError)
            else:
                assert isinstance(exc, errors.InvalidArgumentError) and "format" in str(exc)
            assert not out.value
        else:
            COUNTS["texture.accepted"] += 1
            assert valid, f"invalid {w}x{h} fmt {fmt} accepted"
            n = w * h * 4
            v = np.full(4, fill, np.float32)
            rc2 = _lib.fn("sp_texture_clear")(out, fptr(v))
            if not math.isfinite(fill):
                assert rc2 and isinstance(rejected(rc2), errors.InvalidArgumentError)
            data = np.random.default_rng(w * 7 + h).normal(size=n).astype(np.float32)
            assert _lib.fn("sp_texture_upload")(out, fptr(data), C.c_size_t(n)) == 0
            # a wrong count is rejected before anything is read
            bad = _lib.fn("sp_texture_upload")(out, fptr(data), C.c_size_t(n - 1))
            assert bad and isinstance(rejected(bad), errors.InvalidArgumentError)
            back = np.empty(n, np.float32)
            assert _lib.fn("sp_texture_read")(out, fptr(back), C.c_size_t(n)) == 0
            if fmt == 0:
                assert np.array_equal(back, data)
            elif fmt == 1:
                assert np.allclose(back, data, rtol=2e-3, atol=1e-4)
            else:   # unsigned normalised 8 bits: clamped to [0, 1], steps of 1/255
                assert np.allclose(back, np.clip(data, 0, 1), atol=0.5 / 255 + 1e-6)
    finally:
        _lib.fn("sp_texture_destroy")(out)
    no_gl_error(ctx)


# ---------------------------------------------------------------- surface

def _small_hash(method, radius, atoms, vel=None, hash_function=0):
    """A hash for `atoms` whose cells an atom's box spans at most 3 per axis."""
    d = _lib.HashDesc()
    d.method = method
    d.hash_function = hash_function
    d.hash_size = 1021
    d.radius = f32(radius)
    d.cell_size = f32(max(2.0 * radius if method == 2 else radius, 1.5))
    out = C.c_void_p()
    rc = _lib.fn("sp_hash_create")(C.byref(d), C.byref(out))
    if rc:
        rejected(rc)
        return None
    x = np.ascontiguousarray(atoms, np.float32)
    vv = None if vel is None else np.ascontiguousarray(vel, np.float32)
    rc = _lib.fn("sp_hash_build")(out, fptr(x), None if vv is None else fptr(vv), len(x))
    if rc:
        rejected(rc)
        _lib.fn("sp_hash_destroy")(out)
        return None
    return out


class _SurfaceView:
    """What surfpart_study.longrun.check_invariants needs of a Surface."""

    def __init__(self, handle, desc):
        self.handle = handle
        self.desc = desc
        self.count = desc["particle_count"]

    def params(self):
        return dict(self.desc)


_pos = lambda lo, hi: st.floats(min_value=f32(lo), max_value=f32(hi), width=32)
surface_fields = mostly_valid(
    {"particle_count": st.sampled_from([0, 1, 2, 3, 17, 100, 1000]), "radius": _pos(0.3, 8.0),
     "scale": st.sampled_from([0.0, 1.0, 17.2]), "threshold": _pos(0.01, 0.5),
     "feedback": _pos(0.0, 30.0), "dt": _pos(0.005, 0.06), "max_step": _pos(0.01, 2.0),
     "eps_grad": st.sampled_from([0.0, 1e-6, 1e-4]), "kernel": st.sampled_from([0, 1]),
     "no_environment": st.sampled_from([0, 1]), "format": st.sampled_from([0, 0, 1]),
     "no_collision_filter": st.sampled_from([0, 1]), "hash_method": st.sampled_from([0, 1, 2]),
     "reseed_lost": st.sampled_from([0, 1]), "seed": st.integers(0, 2 ** 32 - 1),
     "trap_steps": st.sampled_from([0, 1, 40, 4096]), "trap_residual": st.sampled_from([0.0, 0.01, 0.5]),
     "hash_function": st.sampled_from([0, 0, 1])},
    {"particle_count": st.sampled_from([-1, TWO24, I32_MAX, -(2 ** 31)]),
     "radius": wild_float(), "scale": wild_float(), "threshold": wild_float(), "feedback": wild_float(),
     "dt": wild_float(), "max_step": wild_float(), "eps_grad": wild_float(),
     "kernel": st.sampled_from([2, -1, I32_MAX]), "format": st.sampled_from([2, -3]),
     "hash_method": st.sampled_from([3, -1]), "trap_steps": st.sampled_from([-1, 4097, I32_MAX]),
     "hash_function": st.sampled_from([2, -1, I32_MAX]),
     "trap_residual": wild_float()})

MUST_BE_POSITIVE = ("radius", "scale", "threshold", "dt", "max_step", "eps_grad", "trap_residual")


@fuzz
@given(f=surface_fields, n_atoms=st.integers(1, 6), spread=wild_float(0.1, 10.0),
       atom_speed=st.sampled_from([0.0, 1.0, 100.0, 1e4]), seed=st.integers(0, 2 ** 32 - 1),
       steps=st.integers(1, 3))
def test_surface_desc(ctx, f, n_atoms, spread, atom_speed, seed, steps):
    """sp_surface_create with random desc fields; an accepted surface is
    stepped over a few random atoms and keeps the invariants."""
    d = _lib.SurfaceDesc()
    for k, v in f.items():
        setattr(d, k, v)
    note(f"desc {f}")
    resolved = _lib.SurfaceDesc.from_buffer_copy(d)
    _lib.fn("sp_surface_desc_defaults")(C.byref(resolved))
    r = _lib.struct_dict(resolved)
    must_reject = (any(not finite_pos(r[k]) for k in MUST_BE_POSITIVE)
                   or not math.isfinite(r["feedback"]) or r["feedback"] < 0
                   or r["particle_count"] < 1 or r["particle_count"] >= TWO24
                   or r["kernel"] not in (0, 1) or r["format"] not in (0, 1)
                   or r["hash_method"] not in (0, 1, 2) or r["hash_function"] not in (0, 1))
    out = C.c_void_p()
    rc = _lib.fn("sp_surface_create")(ctx.handle, C.byref(d), C.byref(out))
    if rc:
        COUNTS["surface.rejected"] += 1
        exc = rejected(rc)
        assert exc.name != "SP_ERR_GL", exc
        assert not out.value
        no_gl_error(ctx)
        return
    COUNTS["surface.accepted"] += 1
    try:
        assert not must_reject, f"accepted an invalid desc {r}"
        assert r["feedback"] * r["dt"] < 2.0
        got = _lib.SurfaceDesc()
        assert _lib.fn("sp_surface_get_desc")(out, C.byref(got)) == 0
        desc = _lib.struct_dict(got)
        rng = np.random.default_rng(seed)
        atoms = (rng.normal(size=(n_atoms, 3)) * (spread if math.isfinite(spread) else 1.0)).astype(np.float32)
        if not np.isfinite(atoms).all():
            atoms = np.zeros((n_atoms, 3), np.float32)
        vel = (rng.normal(size=(n_atoms, 3)) * atom_speed).astype(np.float32)
        hs = _small_hash(desc["hash_method"], desc["radius"], atoms, vel, desc["hash_function"])
        if hs is None:
            return
        try:
            assert _lib.fn("sp_surface_set_hash")(out, hs) == 0
            assert _lib.fn("sp_surface_seed")(out, fptr(atoms), n_atoms, seed) == 0
            rc = _lib.fn("sp_surface_step")(out, steps)
            assert rc == 0, rejected(rc)
            view = _SurfaceView(out, desc)
            inv = check_invariants(view, atoms, vel, surface_params(desc), residual=False)
            assert inv["ok"], f"{inv['violations']} for desc {desc}"
        finally:
            _lib.fn("sp_hash_destroy")(hs)
    finally:
        _lib.fn("sp_surface_destroy")(out)
    no_gl_error(ctx)


# ---------------------------------------------------------------- hash

hash_fields = mostly_valid(
    {"method": st.sampled_from([0, 1, 2]),
     "hash_size": st.one_of(st.sampled_from([0, 1, 2, 689, 6067, 99817, 1 << 20]), st.integers(1, 1 << 16)),
     "cell_size": _pos(0.5, 20.0), "offset": _pos(-10.0, 10.0), "radius": _pos(0.3, 5.0),
     "texture_width": st.sampled_from([0, 1, 7, 64, 4096]), "max_texture_size": st.sampled_from([0, 4096, 16384]),
     "hash_function": st.sampled_from([0, 0, 1])},
    {"method": st.sampled_from([3, -1]), "hash_size": st.sampled_from([-1, TWO24, I32_MAX, -(2 ** 31)]),
     "cell_size": wild_float(), "offset": wild_float(), "radius": wild_float(),
     "texture_width": st.sampled_from([-1, 16384, 16385, I32_MAX]),
     "max_texture_size": st.sampled_from([-1, 1, 8, I32_MAX]),
     "hash_function": st.sampled_from([2, -1, I32_MAX])})


def atom_array(n, scale, specials, rng):
    x = (rng.normal(size=(n, 3)) * scale).astype(np.float32)
    for (i, j, v) in specials:
        if n:
            x[i % n, j] = v
    return x


special_entries = st.lists(st.tuples(st.integers(0, 10 ** 6), st.integers(0, 2),
                                     st.sampled_from([NAN, INF, -INF, 1e30, -1e30, 3.4e38, 1e-40, 2.6e7])),
                           max_size=3)


def _estimated_elements(d, x):
    """Cells method A adds an atom to (its box), for skipping huge valid builds."""
    s, r = d["cell_size"], d["radius"]
    if not (finite_pos(s) and finite_pos(r)):
        return 0.0
    per = (2 * r / s + 2) ** 3 if d["method"] != 2 else 1
    return per * len(x)


@fuzz
@given(f=hash_fields, n=st.sampled_from([0, 1, 2, 5, 50]), scale=st.sampled_from([1.0, 10.0, 1e4]),
       specials=special_entries, with_vel=st.booleans(), big_count=st.sampled_from([None, TWO24, -1]),
       seed=st.integers(0, 2 ** 32 - 1))
def test_hash_desc_and_build(f, n, scale, specials, with_vel, big_count, seed):
    """sp_hash_create / sp_hash_build with random desc fields and atom
    arrays (NaN, inf, huge, denormal values; counts 0, 1, 2^24, -1): a
    non-finite position is rejected naming the first bad index; an accepted
    build returns atom indices in [0, count) from every query."""
    d = _lib.HashDesc()
    for k, v in f.items():
        setattr(d, k, v)
    res = _lib.HashDesc.from_buffer_copy(d)
    _lib.fn("sp_hash_desc_defaults")(C.byref(res))
    r = _lib.struct_dict(res)
    out = C.c_void_p()
    assume(not (0 < r["hash_size"] < TWO24 and r["hash_size"] > 1 << 20))
    rc = _lib.fn("sp_hash_create")(C.byref(d), C.byref(out))
    if rc:
        COUNTS["hash.create_rejected"] += 1
        rejected(rc)
        assert not out.value
        return
    COUNTS["hash.created"] += 1
    try:
        assert finite_pos(r["cell_size"]) and finite_pos(r["radius"]) and math.isfinite(r["offset"])
        assert 1 <= r["hash_size"] < TWO24 and r["method"] in (0, 1, 2) and r["hash_function"] in (0, 1)
        rng = np.random.default_rng(seed)
        x = atom_array(n, scale, specials, rng)
        v = atom_array(n, 1.0, specials[:1], rng) if with_vel else None
        assume(_estimated_elements(r, x) < 1 << 20 or _estimated_elements(r, x) > 1 << 26)
        count = n if big_count is None else big_count
        if count == TWO24:
            x = np.zeros((TWO24, 3), np.float32)   # calloc'd: untouched pages cost nothing
            v = None
        rc = _lib.fn("sp_hash_build")(out, fptr(x), None if v is None else fptr(v), count)
        bad_x = [i for i in range(min(n, len(x))) if not np.isfinite(x[i]).all()] if count == n else []
        if rc:
            COUNTS["hash.build_rejected"] += 1
            exc = rejected(rc)
            m = re.search(r"(positions|velocities)\[(\d+)\]", str(exc))
            if count == n and bad_x:
                # atoms are checked in order, position then velocity: the
                # message names the first bad one, the non-finite one, an
                # earlier atom out of range, or an earlier (or the same)
                # atom's non-finite velocity
                assert m, exc
                i = int(m.group(2))
                if m.group(1) == "velocities":
                    assert v is not None and i <= bad_x[0] and not np.isfinite(v[i]).all(), exc
                else:
                    assert i < bad_x[0] or (i == bad_x[0] and isinstance(exc, errors.InvalidArgumentError)), exc
            return
        COUNTS["hash.built"] += 1
        assert count == n and 0 <= count < TWO24, f"count {count} accepted"
        assert not bad_x, f"non-finite position {bad_x[0]} accepted"
        if v is not None:
            assert np.isfinite(v).all(), "non-finite velocity accepted"
        stats = _lib.HashStats()
        assert _lib.fn("sp_hash_get_stats")(out, C.byref(stats)) == 0
        assert stats.atom_count == count
        if r["method"] == 2:
            assert stats.added_elements == count
        else:
            assert stats.added_elements >= count or r["method"] == 1
        for p in list(x[:3]) + [rng.normal(size=3).astype(np.float32) * scale]:
            p = np.ascontiguousarray(p, np.float32)
            found = C.c_int()
            idx = np.zeros(64, np.int32)
            rc = _lib.fn("sp_hash_query")(out, fptr(p), idx.ctypes.data_as(_lib.c_int32_p), 64,
                                          C.byref(found))
            assert rc == 0, rejected(rc)
            got = idx[:min(found.value, 64)]
            assert np.all((got >= 0) & (got < count))
    finally:
        _lib.fn("sp_hash_destroy")(out)


@fuzz
@given(n=st.integers(0, 40), scale=st.sampled_from([1.0, 1e3, 1e7, 1e20, 3e38]),
       cell=wild_float(1e-3, 100.0), offset=wild_float(-1e3, 1e3),
       h=st.one_of(st.sampled_from([0, -1, 1, 2, 6067, 16777213, TWO24 - 1, TWO24, I32_MAX]),
                   st.integers(1, TWO24 - 1)),
       specials=special_entries, seed=st.integers(0, 2 ** 32 - 1))
def test_hash_indices(n, scale, cell, offset, h, specials, seed):
    """sp_hash_indices (Eq 52-53 in float): rejected for a non-finite point
    (naming its index), a bad cell size or hash size; otherwise every bucket
    is an integer in [0, h) equal to the NumPy float32 re-computation."""
    rng = np.random.default_rng(seed)
    with np.errstate(over="ignore", invalid="ignore"):
        p = atom_array(n, scale, specials, rng)
    out = np.full(max(n, 1), -7.0, np.float32)
    rc = _lib.fn("sp_hash_indices")(fptr(p), n, f32(cell), f32(offset), h, fptr(out))
    bad = [i for i in range(n) if not np.isfinite(p[i]).all()]
    if rc:
        COUNTS["indices.rejected"] += 1
        exc = rejected(rc)
        if bad and finite_pos(f32(cell)) and math.isfinite(f32(offset)) and 1 <= h < TWO24:
            assert f"points[{bad[0]}]" in str(exc), exc
        return
    COUNTS["indices.accepted"] += 1
    assert not bad and 1 <= h < TWO24 and finite_pos(f32(cell)) and math.isfinite(f32(offset))
    got = out[:n]
    assert np.all((got >= 0) & (got < h) & (got == np.floor(got)))
    want = hr.hash_indices_float32(p, f32(cell), f32(offset), h)
    assert np.array_equal(got, want)


# ---------------------------------------------------------------- atoms

vec3 = st.lists(wild_float(-50.0, 50.0), min_size=3, max_size=3)
ok_vec3 = st.lists(_pos(-30.0, 30.0), min_size=3, max_size=3)
box_lo = st.lists(_pos(-40.0, -10.0), min_size=3, max_size=3)
box_hi = st.lists(_pos(10.0, 40.0), min_size=3, max_size=3)
atoms_fields = mostly_valid(
    {"effects": st.sampled_from([0, 1, 2, 3, 5, 7, 9, 15]), "kernel_radius": _pos(2.0, 10.0),
     "rest_density": _pos(0.01, 0.2), "mass": st.sampled_from([0.0, 1.0, 1.75, 8.3]),
     "stiffness": st.sampled_from([0.0, 5.0, 20.0]), "viscosity": st.sampled_from([0.0, 0.1, 0.5]),
     "dt": st.sampled_from([0.0, 0.01, 0.05, 0.2]), "integrator": st.sampled_from([0, 1]),
     "gravity": ok_vec3, "box_min": box_lo, "box_max": box_hi, "wall_stiffness": _pos(1.0, 100.0),
     "bullet_position": ok_vec3, "bullet_velocity": ok_vec3, "bullet_radius": _pos(0.5, 4.0),
     "max_speed": st.sampled_from([0.0, 10.0, 100.0])},
    {"effects": st.sampled_from([16, 0xFFFFFFFF, 0x80000000]), "kernel_radius": wild_float(),
     "rest_density": wild_float(), "mass": wild_float(), "stiffness": wild_float(),
     "viscosity": wild_float(), "dt": wild_float(), "integrator": st.sampled_from([2, -1]),
     "gravity": vec3, "box_min": vec3, "box_max": vec3, "wall_stiffness": wild_float(),
     "bullet_position": vec3, "bullet_velocity": vec3, "bullet_radius": wild_float(),
     "max_speed": wild_float()})


@fuzz
@given(f=atoms_fields, n=st.integers(1, 40), spacing=st.sampled_from([0.0, 0.5, 3.0, 1e4]),
       specials=special_entries, with_vel=st.booleans(), count=st.sampled_from([None, 0, -1, TWO24]),
       steps=st.integers(0, 20), seed=st.integers(0, 2 ** 32 - 1))
def test_atoms_desc_and_arrays(f, n, spacing, specials, with_vel, count, steps, seed):
    """sp_atoms_create / step / get with random desc fields and arrays:
    non-finite inputs are rejected naming the first bad index, a dt above
    sp_atoms_max_dt is rejected, accepted atoms stay finite after steps."""
    d = _lib.AtomsDesc()
    for k, v in f.items():
        if k in ("gravity", "box_min", "box_max", "bullet_position", "bullet_velocity"):
            setattr(d, k, (C.c_float * 3)(*v))
        else:
            setattr(d, k, v)
    d.count = n if count is None else count
    rng = np.random.default_rng(seed)
    x = (rng.normal(size=(n, 3)) * (spacing or 1.0) * (1.0 if spacing else 0.0)).astype(np.float32)
    for (i, j, val) in specials:
        x[i % n, j] = val
    v = (rng.normal(size=(n, 3)) * 3).astype(np.float32) if with_vel else None
    if d.count == TWO24:
        x = np.zeros((TWO24, 3), np.float32)
        v = None
    res = _lib.AtomsDesc.from_buffer_copy(d)
    _lib.fn("sp_atoms_desc_defaults")(C.byref(res))
    mdt = float(_lib.fn("sp_atoms_max_dt")(C.byref(res)))
    out = C.c_void_p()
    rc = _lib.fn("sp_atoms_create")(C.byref(d), fptr(x), None if v is None else fptr(v), C.byref(out))
    bad = [i for i in range(n) if not np.isfinite(x[i]).all()] if d.count == n else []
    if rc:
        COUNTS["atoms.rejected"] += 1
        exc = rejected(rc)
        if bad and "desc." not in str(exc) and d.count == n:
            assert f"positions[{bad[0]}]" in str(exc), exc
        return
    COUNTS["atoms.accepted"] += 1
    try:
        assert d.count == n, f"count {d.count} accepted for {n} atoms"
        assert not bad, f"non-finite position {bad[0]} accepted"
        assert res.dt <= mdt, f"dt {res.dt} > max_dt {mdt} accepted"
        for k in ("kernel_radius", "rest_density", "mass", "stiffness", "viscosity", "dt",
                  "wall_stiffness", "bullet_radius", "max_speed"):
            assert finite_pos(getattr(res, k)), f"{k} = {getattr(res, k)} accepted"
        rc = _lib.fn("sp_atoms_step")(out, steps)
        assert rc == 0, rejected(rc)
        xs = np.empty((n, 3), np.float32)
        vs = np.empty((n, 3), np.float32)
        rho = np.empty(n, np.float32)
        assert _lib.fn("sp_atoms_get")(out, fptr(xs), fptr(vs), fptr(rho)) == 0
        assert np.isfinite(xs).all() and np.isfinite(vs).all() and np.isfinite(rho).all(), \
            f"non-finite atoms after {steps} steps, desc {_lib.struct_dict(res)}"
        if steps:   # speeds are clamped in the steps, not at create
            sp = np.sqrt((vs.astype(np.float64) ** 2).sum(1))
            assert sp.max(initial=0) <= res.max_speed * (1 + 1e-5) + 1e-6
    finally:
        _lib.fn("sp_atoms_destroy")(out)


# ---------------------------------------------------------------- neighbours

neighbour_fields = mostly_valid(
    {"resolution": st.sampled_from([0, 16, 17, 64, 200, 512]), "radius": _pos(0.05, 2.0),
     "strength": _pos(0.1, 5.0), "damping": _pos(0.0, 5.0), "keep_normal": st.sampled_from([0, 1]),
     "fixed_projection": st.sampled_from([0, 1]), "dispersion_factor": _pos(0.05, 2.0),
     "max_speed": st.sampled_from([0.0, 1.0, 20.0]), "seed": st.integers(0, 2 ** 32 - 1),
     "accumulate_fp32": st.sampled_from([0, 1]), "no_speed_limit": st.sampled_from([0, 1]),
     "front_particle_reads": st.sampled_from([0, 1]), "tangent_plane_dispersion": st.sampled_from([0, 1])},
    {"resolution": st.sampled_from([-1, 8, 15, 16385, I32_MAX]), "radius": wild_float(),
     "strength": wild_float(), "damping": wild_float(), "dispersion_factor": wild_float(),
     "max_speed": wild_float(), "keep_normal": st.sampled_from([-1, 2, I32_MAX]),
     "accumulate_fp32": st.sampled_from([-1, 2, I32_MAX]),
     "no_speed_limit": st.sampled_from([-1, 2]), "front_particle_reads": st.sampled_from([-1, 2]),
     "tangent_plane_dispersion": st.sampled_from([-1, 2])})


@fuzz
@given(f=neighbour_fields, bound_c=vec3, bound_r=wild_float(0.1, 100.0), n=st.integers(1, 300),
       steps=st.integers(1, 3), disperse=st.booleans(), seed=st.integers(0, 2 ** 32 - 1))
def test_neighbours_desc(ctx, f, bound_c, bound_r, n, steps, disperse, seed):
    """sp_neighbours_create / set_bounds / step / disperse with random
    fields over a small settled-ish surface: bad fields rejected; accepted
    ones keep the surface finite and |P_rep| within the resolved max_speed;
    a pass-2 sprite larger than the point size limit is a LimitError."""
    rng = np.random.default_rng(seed)
    atoms = (rng.normal(size=(5, 3)) * 2).astype(np.float32)
    hs = _small_hash(0, 3.0, atoms)
    sd = _lib.SurfaceDesc()
    sd.particle_count = n
    surf = C.c_void_p()
    assert _lib.fn("sp_surface_create")(ctx.handle, C.byref(sd), C.byref(surf)) == 0
    nb = C.c_void_p()
    try:
        assert _lib.fn("sp_surface_set_hash")(surf, hs) == 0
        assert _lib.fn("sp_surface_seed")(surf, fptr(atoms), 5, seed) == 0
        d = _lib.NeighboursDesc()
        for k, v in f.items():
            setattr(d, k, v)
        rc = _lib.fn("sp_neighbours_create")(surf, C.byref(d), C.byref(nb))
        if rc:
            COUNTS["neighbours.rejected"] += 1
            exc = rejected(rc)
            assert exc.name != "SP_ERR_GL", exc
            return
        COUNTS["neighbours.accepted"] += 1
        got = _lib.NeighboursDesc()
        assert _lib.fn("sp_neighbours_get_desc")(nb, C.byref(got)) == 0
        desc = _lib.struct_dict(got)
        assert 16 <= desc["resolution"] <= ctx.max_texture_size
        for k in ("radius", "strength", "dispersion_factor"):
            assert finite_pos(desc[k]), f"{k} = {desc[k]} accepted"
        assert math.isfinite(desc["damping"]) and desc["damping"] >= 0
        c = np.ascontiguousarray(bound_c, np.float32)
        rc = _lib.fn("sp_neighbours_set_bounds")(nb, fptr(c), f32(bound_r))
        if rc:
            COUNTS["neighbours.bounds_rejected"] += 1
            rejected(rc)
            assert not (np.isfinite(c).all() and finite_pos(f32(bound_r)))
            return
        ppu = desc["resolution"] / (2.0 * f32(bound_r))
        size = 2 * math.ceil(desc["radius"] * ppu) + 2 if math.isfinite(desc["radius"] * ppu) else math.inf
        for _ in range(steps):
            rc = _lib.fn("sp_neighbours_step")(nb)
            if rc:
                COUNTS["neighbours.step_rejected"] += 1
                exc = rejected(rc)
                assert isinstance(exc, errors.LimitError) and size > ctx.info()["max_point_size"], exc
                return
            assert size <= ctx.info()["max_point_size"], \
                f"sprite of {size} px accepted (limit {ctx.info()['max_point_size']})"
            if disperse:
                assert _lib.fn("sp_neighbours_disperse")(nb) == 0
            assert _lib.fn("sp_surface_step")(surf, 1) == 0
        COUNTS["neighbours.stepped"] += 1
        view = _SurfaceView(surf, _lib.struct_dict(_surface_desc(surf)))
        limit = None if desc["no_speed_limit"] else desc["max_speed"]   # unclamped: the largest stored
        inv = check_invariants(view, atoms, np.zeros_like(atoms), repulsion_limit=limit,
                               residual=False)
        assert inv["ok"], f"{inv['violations']} for {desc}, bound {bound_r}"
    finally:
        _lib.fn("sp_neighbours_destroy")(nb)
        _lib.fn("sp_surface_destroy")(surf)
        _lib.fn("sp_hash_destroy")(hs)
    no_gl_error(ctx)


def _surface_desc(surf):
    d = _lib.SurfaceDesc()
    assert _lib.fn("sp_surface_get_desc")(surf, C.byref(d)) == 0
    return d


# ---------------------------------------------------------------- programs

FILE_NAMES = ["fullscreen.vert", "constraint.frag", "test_constant.frag", "test_broken.frag",
              "kernels.glsl", "", ".", "..", "../Makefile", "../build/libsurfpart.so", "/etc/passwd",
              "missing.frag", "a" * 300, "x\"y.frag", "..//glsl/./fullscreen.vert", "%s%s%n.frag",
              "sub/dir/none.vert", "positions.vert", "repulsion.vert", "sprite.vert", "sprite.frag",
              ".vert", ".frag", "a" * 300 + ".frag", "../build/libsurfpart.so.frag", "kernels.glsl.vert"]
define_text = st.one_of(
    st.none(), st.just(""), st.just("#define SP_HASH_METHOD 2\n"),
    st.just('#include "kernels.glsl"\n'), st.just('#include "missing.glsl"\n'), st.just("#include\n"),
    st.just("#version 450\n"), st.just("%s%n%x\n"),
    st.text(alphabet=st.characters(blacklist_characters="\x00", codec="utf-8"), max_size=300))


@fuzz
@given(vert=st.sampled_from(FILE_NAMES), frag=st.sampled_from(FILE_NAMES), defines=define_text)
def test_program_create(ctx, vert, frag, defines):
    """sp_program_create with odd file names (missing, directories, paths
    out of glsl/, binary files, format strings, 300 characters) and random
    defines: a program or a ShaderError / IOFailure naming the problem; a
    vertex file not ending in .vert or a fragment file not ending in .frag
    is refused (INVALID_ARGUMENT) before GL sees it (Mesa 22.3 reads freed
    memory linking swapped stages, BUG-MESA-LINK)."""
    out = C.c_void_p()
    rc = _lib.fn("sp_program_create")(ctx.handle, vert.encode(), frag.encode(),
                                      None if defines is None else defines.encode(), C.byref(out))
    try:
        wrong_stage = not vert.endswith(".vert") or not frag.endswith(".frag")
        if rc:
            COUNTS["program.rejected"] += 1
            exc = rejected(rc)
            assert isinstance(exc, (errors.ShaderError, errors.IOFailure, errors.InvalidArgumentError)), exc
            if wrong_stage:
                assert isinstance(exc, errors.InvalidArgumentError) and "must end in" in str(exc), exc
        else:
            COUNTS["program.built"] += 1
            assert not wrong_stage, f"built {vert} + {frag}"
    finally:
        _lib.fn("sp_program_destroy")(out)
    no_gl_error(ctx)


def test_null_arguments_are_rejected(ctx):
    """Every entry point given NULL handles or outputs returns an error
    (INVALID_ARGUMENT) with a message; destroy(NULL) is a no-op."""
    calls = [
        ("sp_texture_create", (ctx.handle, 4, 4, 0, None)),
        ("sp_texture_upload", (None, None, C.c_size_t(0))),
        ("sp_texture_read", (None, None, C.c_size_t(0))),
        ("sp_surface_create", (ctx.handle, None, None)),
        ("sp_surface_step", (None, 1)),
        ("sp_surface_read", (None, None, None, None, None)),
        ("sp_surface_seed", (None, None, 1, 1)),
        ("sp_hash_create", (None, None)),
        ("sp_hash_build", (None, None, None, 1)),
        ("sp_hash_query", (None, None, None, 0, None)),
        ("sp_atoms_create", (None, None, None, None)),
        ("sp_atoms_step", (None, 1)),
        ("sp_neighbours_create", (None, None, None)),
        ("sp_neighbours_step", (None,)),
        ("sp_neighbours_set_bounds", (None, None, 1.0)),
        ("sp_context_get_info", (None, None)),
    ]
    for name, args in calls:
        rc = _lib.fn(name)(*args)
        assert rc != 0, name
        exc = rejected(rc)
        assert isinstance(exc, errors.SurfpartError), (name, exc)
        COUNTS["null.rejected"] += 1
    for name in ("sp_texture_destroy", "sp_surface_destroy", "sp_hash_destroy", "sp_atoms_destroy",
                 "sp_neighbours_destroy", "sp_program_destroy", "sp_context_destroy"):
        _lib.fn(name)(None)
    no_gl_error(ctx)

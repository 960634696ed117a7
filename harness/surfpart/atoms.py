"""SPH fluid atoms (thesis section 2) on top of surfpart._lib.

    with Atoms(positions, effects={"sph"}) as a:
        a.step(100)
        x, v, rho = a.positions, a.velocities, a.densities

`default_rest_atoms(seed, count)` gives the thesis' default scene (3.7.1):
100 atoms, kernel radius 7, rest density 0.05, no external forces, relaxed
to rest. The default mass (1.75, DEVIATIONS N-ATOMS-1) is the reading of the
thesis' "average distance between two fluid atoms ... 4.8 units" that
matches the mean over pairs closer than h (4.95) and the cell counts of
Tables 1-4 (surfpart_study.measures.neighbour_distances gives both
readings).
"""
import ctypes as C
import functools

import numpy as np

from . import _lib
from .params import set_field

EFFECTS = {"sph": 1 << 0, "gravity": 1 << 1, "walls": 1 << 2, "bullet": 1 << 3}
INTEGRATORS = {"euler": 0, "semi_implicit": 1}
_FIELDS = {n for n, _ in _lib.AtomsDesc._fields_} - {"count", "effects", "integrator"}


def _effects_bits(effects):
    if effects is None:
        return EFFECTS["sph"]
    if isinstance(effects, int):
        return effects
    if isinstance(effects, str):
        effects = {effects}
    bits = 0
    for e in effects:
        try:
            bits |= EFFECTS[e.lower()]
        except KeyError:
            raise ValueError(f"effects: unknown effect {e!r}; known: {sorted(EFFECTS)}") from None
    return bits


def make_desc(count, effects=None, **fields):
    """An AtomsDesc from keyword fields (fields not given take the library's
    defaults, surfpart.params). effects: a set of names from EFFECTS
    (default {"sph"}), or an int of sp_atom_effect bits."""
    d = _lib.AtomsDesc()
    d.count = int(count)
    d.effects = _effects_bits(effects)
    for name, value in fields.items():
        if name == "integrator":
            d.integrator = INTEGRATORS[value] if isinstance(value, str) else int(value)
        elif name in _FIELDS:
            set_field(d, "sp_atoms_desc", name, value)
        else:
            raise TypeError(f"unknown atoms desc field {name!r}")
    return d


def resolved_desc(count=100, effects=None, **fields):
    """The desc with the library's defaults filled in, as a dict."""
    d = make_desc(count, effects, **fields)
    _lib.fn("sp_atoms_desc_defaults")(C.byref(d))
    return _lib.struct_dict(d)


def max_dt(count=100, effects=None, **fields):
    """sp_atoms_max_dt for these fields."""
    d = make_desc(count, effects, **fields)
    return float(_lib.fn("sp_atoms_max_dt")(C.byref(d)))


def _f32(a, n, what):
    a = np.ascontiguousarray(a, dtype=np.float32)
    if a.shape != (n, 3):
        raise ValueError(f"{what}: shape {a.shape}, expected ({n}, 3)")
    return a


class Atoms(_lib.Owned):
    """One SPH simulation (sp_atoms). Arrays in and out are float32 NumPy."""

    DESTROY = "sp_atoms_destroy"

    def __init__(self, positions, velocities=None, effects=None, **desc_fields):
        x = np.asarray(positions, dtype=np.float32)
        if x.ndim != 2 or x.shape[1] != 3:
            raise ValueError(f"positions: shape {x.shape}, expected (N, 3)")
        self.count = n = x.shape[0]
        x = _f32(x, n, "positions")
        v = None if velocities is None else _f32(velocities, n, "velocities")
        self._handle = None
        self.desc = make_desc(n, effects, **desc_fields)
        h = C.c_void_p()
        _lib.call("sp_atoms_create", C.byref(self.desc), _lib.fptr(x),
                  None if v is None else _lib.fptr(v), C.byref(h))
        self._handle = h


    # -- simulation
    def step(self, n=1):
        _lib.call("sp_atoms_step", self._h(), int(n))
        return self

    def _get(self, which):
        n = self.count
        out = np.empty((n,) if which == 2 else (n, 3), dtype=np.float32)
        ptrs = [None, None, None]
        ptrs[which] = _lib.fptr(out)
        _lib.call("sp_atoms_get", self._h(), *ptrs)
        return out

    @property
    def positions(self):
        return self._get(0)

    @property
    def velocities(self):
        return self._get(1)

    @property
    def densities(self):
        """Eq 14 at the current positions."""
        return self._get(2)

    def set(self, positions=None, velocities=None):
        n = self.count
        x = None if positions is None else _f32(positions, n, "positions")
        v = None if velocities is None else _f32(velocities, n, "velocities")
        _lib.call("sp_atoms_set", self._h(), None if x is None else _lib.fptr(x),
                  None if v is None else _lib.fptr(v))

    def stats(self):
        """The neighbour search's work (sp_atoms_stats): density_evaluations,
        pairs_tested, pairs_within_h."""
        s = _lib.AtomsStats()
        _lib.call("sp_atoms_get_stats", self._h(), C.byref(s))
        return _lib.struct_dict(s)

    def sph_forces(self):
        """The SPH force density (Eq 16 + 17) on every atom, (N, 3)."""
        out = np.empty((self.count, 3), dtype=np.float32)
        _lib.call("sp_atoms_sph_forces", self._h(), _lib.fptr(out))
        return out

    @property
    def resolved(self):
        d = _lib.AtomsDesc.from_buffer_copy(self.desc)
        _lib.fn("sp_atoms_desc_defaults")(C.byref(d))
        return _lib.struct_dict(d)


# ---------------------------------------------------------------- rest state

REST_EPS = 1e-3        # max speed (units per time) that counts as "at rest"
REST_DAMPING = 0.9     # velocity factor applied after every relaxation step
REST_CUBE_SCALE = 0.8  # initial cube side / (count m / rho0)^(1/3)
REST_MAX_STEPS = 40000


def _relax(seed, count, **fields):
    rng = np.random.default_rng(seed)
    desc = resolved_desc(count, {"sph"}, **fields)
    # start from a random cube a little smaller than the rest volume
    # count * m / rho0, so that every atom starts with neighbours; the
    # overdamped relaxation then contracts or expands it as one blob
    side = REST_CUBE_SCALE * (count * desc["mass"] / desc["rest_density"]) ** (1.0 / 3.0)
    x0 = (rng.random((count, 3)) - 0.5) * side
    with Atoms(x0.astype(np.float32), effects={"sph"}, **fields) as a:
        steps = 0
        while steps < REST_MAX_STEPS:
            a.step(1)
            steps += 1
            v = a.velocities * np.float32(REST_DAMPING)
            a.set(velocities=v)
            if float(np.sqrt((v.astype(np.float64) ** 2).sum(1)).max()) < REST_EPS:
                break
        x = a.positions
    return x, steps


@functools.lru_cache(maxsize=16)
def _rest_cached(seed, count):
    x, steps = _relax(seed, count)
    x.setflags(write=False)
    return x, steps


def default_rest_atoms(seed=0, count=100):
    """The thesis' default atoms at rest (3.7.1): `count` atoms from a seeded
    random cube, relaxed with SPH (defaults: h 7, rho0 0.05, mass 1.75, N-ATOMS-1)
    and velocity damping (x REST_DAMPING per step) until the fastest atom is
    slower than REST_EPS (3000-10500 steps over seeds 0-9; seed 4: 22500). float32
    (N, 3), deterministic for a seed, cached.

    With 100 atoms and seed 0 the blob covers 1807 unique grid cells at cell
    1.5 (thesis Table 1: 1704-1807); its mean distance over pairs closer than
    h is 4.95 (the thesis' 4.8, 3.7.1), its mean nearest-neighbour distance
    1.04 (the atoms pair up)."""
    x, _ = _rest_cached(int(seed), int(count))
    return x.copy()


def rest_steps(seed=0, count=100):
    """Steps the relaxation of default_rest_atoms took."""
    return _rest_cached(int(seed), int(count))[1]

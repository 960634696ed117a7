"""Probes for the parts of the iso-surface that no particle has found
(van Kooten 2006, 4.2, on disconnected components and new holes):
sp_surface_set_probe on a surfpart.surface.Surface. Beyond the thesis,
inside the Shader Model 3.0 profile (csrc/adapt.c, DEVIATIONS N-PROBE-1).

    set_probe(surface, probes_per_step=16, cell_size=2 * d)

Each constraint step then renders the particles into an occupancy hash of
cells of side cell_size, and about probes_per_step particles (each only if
another shares its cell) try a point of a random atom's sphere moved onto
F = T by Newton steps: where it lands with no particle in the 3 x 3 x 3
cells around, the particle moves there. Decided on the GPU; no readback.
"""
import ctypes as C

from . import _lib

import math

__all__ = ["set_probe", "get_probe", "accept_below", "even_density", "CELL_PER_D"]

# The occupancy cell in units of the even spacing d (surfpart.sizing): an
# evenly covered surface puts about (2 d)^2 / (sqrt(3) / 2 d^2) ~ 4.6
# particles in each cell it crosses, so an empty 3 x 3 x 3 block (6 d
# across) means a gap no covered surface has (DEVIATIONS N-PROBE-1).
CELL_PER_D = 2.0


def accept_below(fill, cell_per_d=CELL_PER_D):
    """The particle count below which a probe may land, for `fill` in [0, 1]:
    0 gives 1 (only where no particle is); otherwise fill x the fewest
    particles an evenly covered surface puts in the 3 x 3 x 3 block around a
    point of it: the surface holds at least the disc of radius one cell
    there (the point lies in the central cell), pi (cell_per_d d)^2, at
    (sqrt(3) / 2) d^2 per particle: 14.5 for 2 d cells."""
    if fill <= 0.0:
        return 1.0
    return max(1.0, fill * math.pi * cell_per_d ** 2 / (math.sqrt(3.0) / 2.0))


def even_density(d, h_p, strength):
    """sigma of Eq 45 (spiky kernel of radius h', scale c, the self term
    included: N-REF-2) of a particle of an infinite hexagonal lattice of
    spacing d: the density an even cover at spacing d gives."""
    k = int(math.ceil(h_p / d)) + 1
    total = 0.0
    for i in range(-k, k + 1):
        for j in range(-k, k + 1):
            x, y = d * (i + 0.5 * j), d * (math.sqrt(3.0) / 2.0) * j
            r = math.hypot(x, y)
            if r < h_p:
                total += 15.0 / (math.pi * h_p ** 6) * (h_p - r) ** 3
    return strength * total


def set_probe(surface, probes_per_step=16, cell_size=1.0, hash_size=0, newton_steps=0, accept_below=0.0,
              adapt_rate=0.0, death_sigma=0.0, fission_sigma=0.0, alive=0):
    """Probes on (probes_per_step > 0) or off (0). hash_size 0: the smallest
    prime >= the particle count; newton_steps 0: 8; accept_below 0: 1 (a probe
    lands only where the 27 cells around hold no particle). adapt_rate > 0: the
    count adapts within the surface's particle count (the budget): particles die
    where sigma > death_sigma and dead ones are born where probes land or
    beside their partner texel's particle when its sigma < fission_sigma;
    alive > 0 keeps only the first `alive` particles alive at the next step."""
    d = _lib.ProbeDesc(int(probes_per_step), float(cell_size), int(hash_size), int(newton_steps),
                       float(accept_below), float(adapt_rate), float(death_sigma), float(fission_sigma),
                       int(alive))
    _lib.call("sp_surface_set_probe", surface.handle, C.byref(d))


def get_probe(surface):
    d = _lib.ProbeDesc()
    _lib.call("sp_surface_get_probe", surface.handle, C.byref(d))
    return _lib.struct_dict(d)

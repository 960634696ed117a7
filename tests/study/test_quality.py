"""The run report's quality measures (surfpart.quality) against
independent float64 references: the GPU ray cast of F = T against the
analytic sphere and the float64 ray cast of surfpart_study.reference.surface,
coverage of evenly spread particles (no holes), the nearest-neighbour
evenness against a brute force, the residual against the reference field."""
import math

import numpy as np
import pytest

from surfpart import quality, sizing
from surfpart.spatial_hash import SpatialHash
from surfpart.surface import Camera, Surface
from surfpart_study import reference as ref
from surfpart_study.reference import SurfaceParams
from surfpart_study.reference import surface as rsurf

P = SurfaceParams()
R_SPHERE = 3.0 * math.sqrt(1 - 0.05 ** (1 / 3))


def _surface(ctx, atoms, n=64, **kw):
    h = SpatialHash(method="A", hash_size=6067, cell_size=1.5)
    h.build(np.asarray(atoms, np.float32))
    s = Surface(ctx, particle_count=n, hash_method="A", **kw)
    s.set_hash(h)
    return s, h


def test_raycast_of_one_atom_is_its_sphere(ctx):
    """The GPU ray cast of a lone atom is the projection of the sphere of
    radius h sqrt(1 - T^(1/3)): every pixel centre whose ray meets the
    sphere, and no other (none lies within 1e-4 of the silhouette here), and
    the hit distance within the bisection's 0.375 / 2^8."""
    atoms = np.array([[0.4, -0.3, 0.2]], np.float32)
    s, h = _surface(ctx, atoms)
    with quality.Raycaster(s) as rc:
        eye = np.array([0.4, -0.3, 10.2])
        cam = Camera(eye=tuple(eye), target=(0.4, -0.3, 0.2))
        c, r = quality.atoms_bound(atoms, 3.0)
        img, info = rc.render(cam, 96, 64, c, r)
    s.release(); h.release()
    o, dirs = rsurf.camera_rays(eye, (0.4, -0.3, 0.2), (0, 1, 0), 40.0, 96, 64)
    oc = o - atoms[0].astype(np.float64)
    b = dirs @ oc
    disc = b * b - (oc @ oc - R_SPHERE ** 2)
    inside = disc > 0
    assert np.abs(disc).min() > 1e-4
    assert np.array_equal(img[..., 0] > 0.5, inside)
    t = -b - np.sqrt(np.where(inside, disc, 0))
    assert np.abs(img[..., 1][inside] - t[inside]).max() < 0.375 / 2 ** 8 + 1e-4
    assert info["step"] == pytest.approx(3.0 / 8)


def test_raycast_of_the_blob_equals_the_float64_reference(ctx, rest_atoms):
    """The rest blob at 64 x 64: the GPU ray cast (float32, through the hash,
    step h / 8) and the float64 one (exact field, step h / 32) see the
    surface in the same pixels but for at most 1 % of the surface's pixels,
    all on its silhouette (a pixel whose 4-neighbours disagree)."""
    atoms = np.asarray(rest_atoms, np.float32)
    s, h = _surface(ctx, atoms)
    c, r = quality.atoms_bound(atoms, 3.0)
    eye = c + np.array([0.0, 0.0, 45.0])
    cam = Camera(eye=tuple(eye), target=tuple(c))
    with quality.Raycaster(s) as rc:
        img, _ = rc.render(cam, 64, 64, c, r)
    s.release(); h.release()
    gpu = img[..., 0] > 0.5
    cpu, _ = rsurf.raycast(atoms, P, eye, c, width=64, height=64)
    assert cpu.sum() > 500
    diff = gpu != cpu
    print(f"{diff.sum()} of {cpu.sum()} surface pixels differ")
    assert diff.sum() <= 0.01 * cpu.sum(), (diff.sum(), cpu.sum())
    pad = np.pad(cpu, 1, mode="edge")
    edge = ((pad[1:-1, 1:-1] != pad[:-2, 1:-1]) | (pad[1:-1, 1:-1] != pad[2:, 1:-1]) |
            (pad[1:-1, 1:-1] != pad[1:-1, :-2]) | (pad[1:-1, 1:-1] != pad[1:-1, 2:]))
    assert not (diff & ~edge).any()


def fibonacci_sphere(n, radius, centre):
    """n nearly evenly spread points on a sphere (the golden-angle spiral)."""
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    phi = math.pi * (1 + 5 ** 0.5) * i
    rr = np.sqrt(1 - z * z)
    return (np.c_[rr * np.cos(phi), rr * np.sin(phi), z] * radius + centre).astype(np.float32)


@pytest.mark.parametrize("n", [500, 4000])
def test_evenly_spread_particles_leave_no_holes(ctx, n):
    """Particles spread evenly over a lone atom's sphere, drawn with the
    rule's sprite radius (SPRITE_PER_D x the even spacing of the measured
    area): every visible pixel of the sphere is covered (coverage >= 0.999
    against the analytic projection, the ray cast agreeing), and so is it
    with a random rotation of the lattice."""
    centre = np.array([1.0, 2.0, -1.0])
    atoms = centre[None].astype(np.float32)
    d = sizing.even_spacing(sizing.surface_area(atoms), n)
    sprite = sizing.SPRITE_PER_D * d
    p = fibonacci_sphere(n, R_SPHERE, centre)
    s, h = _surface(ctx, atoms, n=n)
    s.write(p)
    s.step(1)          # normals for the renderer's culling; F = T already: the particles stay
    eye = centre + [0.0, 3.0, 11.0]
    cam = Camera(eye=tuple(eye), target=tuple(centre), sprite_radius=sprite)
    with quality.Raycaster(s) as rc:
        m = quality.measure(s, rc, cam, 160, 160, atoms, want=("coverage", "residual", "evenness"))
    s.release(); h.release()
    assert m["coverage"]["coverage"] >= 0.999, m["coverage"]
    assert m["residual"]["within"] >= 0.99
    assert m["evenness"]["cv"] < 0.1
    # the ray cast's pixels are the analytic sphere's
    o, dirs = rsurf.camera_rays(eye, centre, (0, 1, 0), 40.0, 160, 160)
    oc = o - centre
    b = dirs @ oc
    inside = b * b - (oc @ oc - R_SPHERE ** 2) > 0
    assert abs(m["coverage"]["iso_pixels"] - inside.sum()) <= 2


def test_coverage_finds_a_hole(ctx):
    """The measure can fail: with a cap of particles removed the uncovered
    pixels are seen, about as many as the cap's projection."""
    centre = np.zeros(3)
    n = 3000
    p = fibonacci_sphere(n, R_SPHERE, centre)
    d = sizing.even_spacing(sizing.surface_area(centre[None]), n)
    keep = p[:, 2] < R_SPHERE * 0.8           # a cap facing the camera (+z) removed
    p = np.where(keep[:, None], p, p[-1])     # the removed ones stacked on the far pole
    s, h = _surface(ctx, centre[None].astype(np.float32), n=n)
    s.write(p)
    s.step(1)
    cam = Camera(eye=(0.0, 0.0, 11.0), target=(0.0, 0.0, 0.0), sprite_radius=sizing.SPRITE_PER_D * d)
    with quality.Raycaster(s) as rc:
        m = quality.measure(s, rc, cam, 128, 128, centre[None], want=("coverage",))
    s.release(); h.release()
    # the cap (radius 0.6 R at z = 0.8 R) seen from z = 11 against the
    # sphere's silhouette, less its rim, which the discs around it cover
    hole = (0.6 * R_SPHERE / (11.0 - 0.8 * R_SPHERE)) ** 2 / math.tan(math.asin(R_SPHERE / 11.0)) ** 2
    assert 0.7 * hole < 1 - m["coverage"]["coverage"] < hole, (m["coverage"], hole)


def test_nn_stats_equal_a_brute_force():
    rng = np.random.default_rng(2)
    p = rng.normal(size=(300, 3))
    status = rng.integers(0, 4, 300)
    got = quality.nn_stats(p, status)
    q = p[status != 1]
    dd = np.linalg.norm(q[:, None] - q[None], axis=-1)
    np.fill_diagonal(dd, np.inf)
    nn = dd.min(axis=1)
    assert got["n"] == len(q)
    assert got["mean"] == pytest.approx(nn.mean(), rel=1e-12)
    assert got["cv"] == pytest.approx(nn.std() / nn.mean(), rel=1e-12)
    # a hexagonal lattice: every nearest distance equal
    g = np.array([[i + 0.5 * (j % 2), j * math.sqrt(3) / 2, 0.0] for i in range(20) for j in range(20)])
    assert quality.nn_stats(g)["cv"] < 1e-9
    assert math.isnan(quality.nn_stats(g[:1])["cv"])


def test_residual_stats_against_the_reference(ctx, rest_atoms):
    """F of the last constraint pass is at the positions before it: the
    positions read, one more step, and that step's F equal the float64
    field there (float32 sums); the statistic equals the reference's."""
    s, h = _surface(ctx, rest_atoms, n=2048)
    s.seed(rest_atoms, seed=4)
    s.step(40)
    before = s.read(("position",))
    s.step(1)
    st = s.read(("position", "velocity"))
    s.release(); h.release()
    got = quality.residual_stats(st["F"], st["status"], 0.05)
    F, _ = ref.field(before["position"].astype(np.float64), rest_atoms, P.h, P.c)
    keep = st["status"] != 1
    np.testing.assert_allclose(st["F"][keep], F[keep], rtol=1e-4, atol=1e-6)
    r = np.abs(F[keep] - 0.05) / 0.05
    assert got["within"] == pytest.approx(np.mean(r < 0.01), abs=2 / keep.sum())
    assert got["p99"] == pytest.approx(np.percentile(r, 99), rel=1e-3, abs=1e-4)
    assert got["lost"] == pytest.approx(1 - keep.mean())

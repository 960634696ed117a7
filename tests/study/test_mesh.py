"""The mesh renderer (csrc/mesh.c, surfpart.mesh) and the agreement measures
of bench splashsurf (surfpart_study.mesh_measures)."""
import math

import numpy as np
import pytest

from surfpart import errors
from surfpart.mesh import Mesh
from surfpart.surface import Camera
from surfpart_study.mesh_measures import area_within, mesh_area, point_mesh_distances, point_triangle_distances

BG = (1.0, 1.0, 1.0)


def _quad(z=0.0, half=1.0):
    v = np.array([[-half, -half, z], [half, -half, z], [half, half, z], [-half, half, z]], np.float32)
    return v, np.array([[0, 1, 2], [0, 2, 3]])


def test_quad_covers_its_projected_square(ctx):
    """A 2 x 2 square at distance 10 under a 40 degree camera spans
    2 / (2 * 10 * tan 20deg) of the image height: its pixels, centred."""
    v, t = _quad()
    cam = Camera(eye=(0, 0, 10), target=(0, 0, 0), background=BG)
    with Mesh(ctx, v, t) as m:
        img = m.render(cam, 200, 200)
    fg = (np.abs(img.astype(int) - 255).sum(axis=2) > 30)
    side = 200 * 2 / (2 * 10 * math.tan(math.radians(20)))
    rows, cols = np.nonzero(fg)
    assert rows.max() - rows.min() + 1 == pytest.approx(side, abs=2)
    assert cols.max() - cols.min() + 1 == pytest.approx(side, abs=2)
    assert (rows.min() + rows.max()) / 2 == pytest.approx(99.5, abs=1)
    assert fg.sum() == pytest.approx(side * side, rel=0.05)
    # lit: the colour is the camera's, brighter than the ambient term alone
    c = img[100, 100].astype(float) / 255
    assert c[2] > c[0] and c[2] > 0.25 * 0.85


def test_nearer_triangle_wins_the_depth_test(ctx):
    v1, t1 = _quad(0.0)
    v2, t2 = _quad(1.0, 0.3)
    v = np.vstack([v1, v2])
    t = np.vstack([t1, t2 + 4])
    cam = Camera(eye=(0, 0, 10), target=(0, 0, 0), background=BG, colour=(0.2, 0.9, 0.2))
    with Mesh(ctx, v, t) as m:
        a = m.render(cam, 100, 100)
    with Mesh(ctx, v2, t2) as m:
        b = m.render(cam, 100, 100)
    np.testing.assert_array_equal(a[45:55, 45:55], b[45:55, 45:55])


def test_bad_meshes_name_the_bound(ctx):
    v, t = _quad()
    with pytest.raises(errors.OutOfRangeError, match=r"triangles\[1\]\[2\] = 7: must be < vertex_count = 4"):
        Mesh(ctx, v, np.array([[0, 1, 2], [0, 2, 7]]))
    bad = v.copy()
    bad[2, 0] = np.nan
    with pytest.raises(errors.InvalidArgumentError, match=r"vertices\[2\]"):
        Mesh(ctx, bad, t)
    with pytest.raises(errors.OutOfRangeError, match="triangle_count = 0"):
        Mesh(ctx, v, np.zeros((0, 3), int))
    with pytest.raises(ValueError, match="shape"):
        Mesh(ctx, v[:, :2], t)


def test_mesh_objects_are_released(ctx):
    before = ctx.object_counts()
    v, t = _quad()
    m = Mesh(ctx, v, t)
    m.render(Camera(eye=(0, 0, 5)), 32, 32)
    assert ctx.object_counts() != before
    m.release()
    m.release()
    assert ctx.object_counts() == before


# ---------------------------------------------------------------- agreement measures

def test_point_triangle_distance_regions():
    a, b, c = np.array([[0.0, 0, 0]]), np.array([[1.0, 0, 0]]), np.array([[0.0, 1, 0]])
    cases = [((0.2, 0.2, 3.0), 3.0),                        # over the face
             ((-1.0, -1.0, 0.0), math.sqrt(2)),              # vertex a
             ((2.0, 0.0, 1.0), math.sqrt(2)),                # vertex b
             ((0.5, -2.0, 0.0), 2.0),                        # edge ab
             ((1.0, 1.0, 0.0), math.sqrt(0.5))]              # edge bc
    for p, d in cases:
        assert point_triangle_distances(np.array([p]), a, b, c)[0] == pytest.approx(d)


def test_point_mesh_distances_match_the_brute_force():
    rng = np.random.default_rng(0)
    # a bumpy height field, triangulated
    n = 30
    xs = np.linspace(0, 1, n)
    X, Y = np.meshgrid(xs, xs, indexing="ij")
    Z = 0.05 * np.sin(6 * X) * np.cos(5 * Y)
    v = np.stack([X, Y, Z], -1).reshape(-1, 3)
    q = (np.arange(n - 1)[:, None] * n + np.arange(n - 1)[None, :]).ravel()
    t = np.vstack([np.stack([q, q + n, q + 1], 1), np.stack([q + 1, q + n, q + n + 1], 1)])
    p = rng.random((200, 3)) * [1, 1, 0.2] - [0, 0, 0.1]
    brute = np.array([point_triangle_distances(np.repeat(x[None], len(t), 0), v[t[:, 0]], v[t[:, 1]],
                                               v[t[:, 2]]).min() for x in p])
    np.testing.assert_allclose(point_mesh_distances(p, v, t), brute, atol=1e-12)


def test_area_within_on_a_plane():
    v, t = _quad(0.0, 1.0)                                  # a 2 x 2 square, area 4
    assert mesh_area(v, t) == pytest.approx(4.0)
    assert area_within(v, t, np.array([[0.0, 0.0, 0.0]]), 10.0) == 1.0
    assert area_within(v, t, np.array([[0.0, 0.0, 5.0]]), 1.0) == 0.0
    # a fine grid of points over the left half: about half the area
    g = np.stack(np.meshgrid(np.linspace(-1, 0, 41), np.linspace(-1, 1, 81), indexing="ij"), -1).reshape(-1, 2)
    pts = np.c_[g, np.zeros(len(g))]
    sub = np.linspace(-1, 1, 21)
    X, Y = np.meshgrid(sub, sub, indexing="ij")
    vv = np.stack([X, Y, np.zeros_like(X)], -1).reshape(-1, 3)
    q = (np.arange(20)[:, None] * 21 + np.arange(20)[None, :]).ravel()
    tt = np.vstack([np.stack([q, q + 21, q + 1], 1), np.stack([q + 1, q + 21, q + 22], 1)])
    assert area_within(vv, tt, pts, 0.03) == pytest.approx(0.5, abs=0.03)


def test_point_triangle_distance_on_degenerate_triangles():
    """A triangle with two equal corners is a segment, one with three a
    point: the distance is the segment's / the point's, never NaN."""
    rng = np.random.default_rng(5)
    p = rng.normal(size=(400, 3))
    a, b = np.array([0.0, 0, 0]), np.array([1.0, 0, 0])
    A, B = np.broadcast_to(a, p.shape), np.broadcast_to(b, p.shape)
    t = np.clip(p[:, 0], 0.0, 1.0)
    seg = np.linalg.norm(p - (a + t[:, None] * (b - a)), axis=1)
    for tri in ((A, A, B), (A, B, B), (A, B, A)):
        np.testing.assert_allclose(point_triangle_distances(p, *tri), seg, atol=1e-12)
    np.testing.assert_allclose(point_triangle_distances(p, A, A, A), np.linalg.norm(p, axis=1), atol=1e-12)


def test_outer_triangles_drop_closed_voids_and_keep_droplets():
    """mesh_measures.outer_triangles against meshes whose parts are known:
    a ball with a void inside (the void's sphere is dropped, exactly the
    triangles of the inner component), and two balls side by side (both
    kept)."""
    from skimage.measure import marching_cubes
    from surfpart_study.mesh_measures import outer_triangles
    g = np.stack(np.meshgrid(*[np.linspace(-2, 2, 41)] * 3, indexing="ij"), -1)
    r = np.linalg.norm(g, axis=-1)
    v, f, _, _ = marching_cubes(np.maximum(r - 1.5, 0.6 - r), 0.0)
    keep = outer_triangles(v, f)
    c = v[f].mean(axis=1) * (4.0 / 40) - 2.0          # triangle centres in the grid's units
    outer = np.linalg.norm(c, axis=1) > 1.0
    assert np.array_equal(keep, outer) and 0 < (~keep).sum() < keep.sum()
    two = np.minimum(np.linalg.norm(g - [1, 0, 0], axis=-1), np.linalg.norm(g + [1, 0, 0], axis=-1)) - 0.7
    v, f, _, _ = marching_cubes(two, 0.0)
    assert outer_triangles(v, f).all()
    assert outer_triangles(np.zeros((0, 3)), np.zeros((0, 3), int)).shape == (0,)

"""Surface particles exported for other tools (surfpart.export, `run
--dump-format`): read back with meshio and plyfile, the files hold the
particles in use with their normals and densities; a played frame's
particles lie on F = T (a float64 evaluation of Eq 43) with unit normals
along -grad F."""
import math
import sys

import meshio
import numpy as np
import pytest
from plyfile import PlyData
from scipy.spatial import cKDTree

from surfpart import sph_scale
from surfpart.export import write_particles
from surfpart.io import write_points

from subproc import run

R = 0.05


def _state(n=50, seed=0):
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(n, 3)).astype(np.float32)
    nrm = p / np.linalg.norm(p, axis=1, keepdims=True)
    st = np.zeros(n, np.int32)
    st[::7] = 1                                          # lost / dead: not written
    sigma = rng.uniform(0.5, 2.0, n).astype(np.float32)
    sigma[::5] = -1.0
    return {"position": p, "normal": nrm.astype(np.float32), "status": st, "sigma": sigma}


@pytest.mark.parametrize("fmt", ["ply", "vtk"])
def test_written_particles_read_back(tmp_path, fmt):
    s = _state()
    keep = s["status"] != 1
    path = tmp_path / f"p.{fmt}"
    assert write_particles(path, s) == keep.sum()
    if fmt == "ply":
        v = PlyData.read(str(path))["vertex"].data
        got = np.stack([v["x"], v["y"], v["z"]], 1)
        nrm = np.stack([v["nx"], v["ny"], v["nz"]], 1)
        dens = v["density"]
        assert v["red"].dtype == np.uint8
        grey = dens < 0
        assert (v["red"][grey] == 128).all() and (v["blue"][~grey] != 128).any()
    else:
        m = meshio.read(str(path))
        got, nrm, dens = m.points, m.point_data["Normals"], m.point_data["density"]
        assert m.cells[0].type == "vertex" and len(m.cells[0].data) == keep.sum()
    np.testing.assert_array_equal(got, s["position"][keep])
    np.testing.assert_array_equal(nrm, s["normal"][keep])
    np.testing.assert_array_equal(np.ravel(dens), s["sigma"][keep])


def test_unknown_format_names_the_option(tmp_path):
    with pytest.raises(ValueError, match="dump-format"):
        write_particles(tmp_path / "p.obj", _state())


def test_run_dump_format_ply_and_vtk_on_the_surface(tmp_path):
    """`surfpart run FILE --particle-radius R --dump-format ply|vtk`: the
    particles read back lie on F = T of the atoms (float64, within 1 % of
    T) and their normals are unit vectors along -grad F (within 2 degrees)."""
    g = np.stack(np.meshgrid(*[np.arange(6)] * 3, indexing="ij"), -1).reshape(-1, 3)
    x = ((g - 2.5) * 2 * R).astype(np.float32)
    write_points(tmp_path / "blob.vtk", x)
    exe = [sys.executable, "-m", "surfpart", "run", str(tmp_path / "blob.vtk"), "--particle-radius", str(R),
           "--quiet", "--set", "camera.width=64", "--set", "camera.height=48"]
    h, T = sph_scale.SURFACE_RADIUS * R, sph_scale.slab_threshold()
    tree = cKDTree(x.astype(np.float64))
    for fmt in ("ply", "vtk"):
        r = run(exe + ["--out", str(tmp_path / fmt), "--dump-format", fmt], timeout=300)
        assert r.returncode == 0, r.stderr
        path = tmp_path / fmt / f"particles_0000.{fmt}"
        if fmt == "ply":
            v = PlyData.read(str(path))["vertex"].data
            p = np.stack([v["x"], v["y"], v["z"]], 1).astype(np.float64)
            nrm = np.stack([v["nx"], v["ny"], v["nz"]], 1).astype(np.float64)
        else:
            m = meshio.read(str(path))
            p, nrm = m.points.astype(np.float64), m.point_data["Normals"].astype(np.float64)
        assert len(p) > 100
        F, G = np.zeros(len(p)), np.zeros((len(p), 3))
        for i, nb in enumerate(tree.query_ball_point(p, h)):
            d = p[i] - x[nb]
            q = 1.0 - (d * d).sum(1) / (h * h)
            F[i] = (q ** 3).sum()
            G[i] = (-6.0 / (h * h) * (q ** 2)[:, None] * d).sum(0)
        assert np.median(np.abs(F - T) / T) < 0.01
        out = -G / np.linalg.norm(G, axis=1, keepdims=True)
        cos = np.clip((out * nrm).sum(1) / np.linalg.norm(nrm, axis=1), -1, 1)
        assert np.degrees(np.arccos(np.percentile(cos, 5))) < 2.0

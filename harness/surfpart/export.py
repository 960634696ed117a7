"""Surface particles as files other tools open (`surfpart run --dump-format`).

    write_particles("out/particles_0000.ply", state)     # state: Surface.read() / Pipeline.state()

Formats (FORMATS):

* ply: binary little-endian PLY (plyfile) with one vertex element: x, y,
  z, nx, ny, nz (the outward unit normal -F^x / |F^x| the constraint pass
  writes, Eq 36's gradient), density (Eq 45's sigma of the last
  repulsion step; -1 where the particle was hidden in pass 1 or no
  repulsion step ran) and red, green, blue (uchar: the density mapped
  onto a blue-to-red ramp over its 2nd-98th percentiles, grey where it is
  unknown). MeshLab, Blender (File > Import > PLY) and ParaView open it.
* vtk: legacy VTK polydata of vertex cells (meshio), point data Normals
  and density. ParaView opens it (Blender through its VTK add-ons).
* npy: the former --dump array, float32 (N, 4): position and status.

Only the particles in use are written: those neither lost nor dead
(status 1, the adaptive count's dead slots included).
"""
import meshio
import numpy as np
from plyfile import PlyData, PlyElement

__all__ = ["write_particles", "FORMATS", "particle_arrays"]

FORMATS = ("npy", "ply", "vtk")


def particle_arrays(state):
    """(positions (M, 3), normals (M, 3), density (M,)) float32 of the
    particles in use (status != 1) of a Surface.read() dict."""
    keep = np.asarray(state["status"]) != 1
    p = np.asarray(state["position"], np.float32)[keep]
    n = np.asarray(state.get("normal", np.zeros_like(state["position"])), np.float32)[keep]
    s = state.get("sigma")
    dens = np.asarray(s, np.float32)[keep] if s is not None else np.full(len(p), -1.0, np.float32)
    return p, n, dens


def _colours(density):
    """uchar (M, 3): blue (low) to red (high) over the 2nd-98th percentile
    of the known densities; grey where the density is unknown (< 0)."""
    c = np.full((len(density), 3), 128, np.uint8)
    known = density >= 0.0
    if known.any():
        lo, hi = np.percentile(density[known], [2, 98])
        t = np.clip((density[known] - lo) / max(hi - lo, 1e-30), 0.0, 1.0)
        c[known] = np.stack([255 * t, 64 + 0 * t, 255 * (1 - t)], 1).astype(np.uint8)
    return c


def write_particles(path, state, fmt=None):
    """Writes the particles of `state` (a Surface.read() dict with
    position, status, normal, sigma) to `path` in `fmt` (default: the
    path's suffix). Returns the number of particles written."""
    path = str(path)
    fmt = (fmt or path.rsplit(".", 1)[-1]).lower()
    if fmt not in FORMATS:
        raise ValueError(f"--dump-format {fmt}: must be one of {', '.join(FORMATS)}")
    if fmt == "npy":
        st = np.asarray(state["status"])
        np.save(path, np.c_[state["position"], st[:, None]].astype(np.float32))
        return int(len(st))
    p, n, dens = particle_arrays(state)
    if fmt == "ply":
        col = _colours(dens)
        v = np.empty(len(p), dtype=[("x", "f4"), ("y", "f4"), ("z", "f4"), ("nx", "f4"), ("ny", "f4"),
                                    ("nz", "f4"), ("density", "f4"), ("red", "u1"), ("green", "u1"),
                                    ("blue", "u1")])
        for i, k in enumerate("xyz"):
            v[k] = p[:, i]
            v["n" + k] = n[:, i]
        v["density"] = dens
        v["red"], v["green"], v["blue"] = col[:, 0], col[:, 1], col[:, 2]
        PlyData([PlyElement.describe(v, "vertex")], text=False, byte_order="<").write(path)
    else:
        cells = [("vertex", np.arange(len(p), dtype=np.int64)[:, None])]
        meshio.write(path, meshio.Mesh(p, cells, point_data={"Normals": n, "density": dens}),
                     file_format="vtk", binary=True)
    return int(len(p))

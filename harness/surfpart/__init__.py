"""surfpart: surface particles for SPH fluids (van Kooten 2006) on OpenGL
3.3 core. The Python side of libsurfpart: NumPy in and out, ctypes under.

    from surfpart import Context, Pipeline, load_scene
    scene = load_scene("scenes/default.toml", overrides={"surface.particle_count": 4096})
    with Context() as ctx, Pipeline(ctx, scene) as pipe:
        pipe.settle()
        image, record = pipe.frame()

Modules, bottom up (one concept each):
  _lib          the ctypes bindings of csrc/surfpart.h and nothing else
  errors        exceptions carrying the library's code and message
  gl            Context, Texture, Program
  atoms         SPH fluid atoms (section 2)
  spatial_hash  the spatial hash of 3.6.2-3.6.3
  surface       surface particles and the constraint pass (3.3-3.5), Camera
  neighbours    the image-space neighbour search, repulsion, dispersion (3.6.4)
  approx        the approximations of 3.8 (AMA, multipoles)
  io            atom files (npy, npz, PLY, VTK)
  scene         scene files (a package): validation, defaults and bounds
  sph_scale     the sizes a simulation's particle radius derives (N-SCALE-1)
  camera_framing  the atoms' bounding sphere and a camera that frames it
  sequence      SPH atoms for a scene, atom-file sequences and their velocities
  sizing        the iso-surface's area, the even spacing d, the sizing rule
  quality       coverage (GPU ray cast of F = T), evenness, residual
  pipeline      the passes a scene's effects call for, the run report
  image, run    PNG output; the `run` command
  cli           the `surfpart` command line
"""
from .atoms import Atoms
from .errors import SurfpartError
from .gl import Context
from .io import read_points
from .neighbours import Neighbours
from .pipeline import Pipeline
from .scene import load_scene, parse_scene
from .spatial_hash import SpatialHash
from .surface import Camera, Surface

__all__ = ["Atoms", "Camera", "Context", "Neighbours", "Pipeline", "SpatialHash", "Surface",
           "SurfpartError", "load_scene", "parse_scene", "read_points"]

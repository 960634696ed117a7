"""Where the atoms are, as a sphere, and a camera that frames it: the
auto-framed camera of the scenes, the benchmarks' camera, and the
orthographic box of the neighbour search's pass 1 (3.6.4) all start from
the same bounding sphere."""
import math

import numpy as np

from .errors import InvalidArgumentError
from .surface import Camera


def bounding_sphere(points, margin=0.0):
    """(centre, radius) of the sphere around the axis-aligned box of
    `points`, grown by `margin`: every point with F > 0 lies inside when
    margin is the surface radius h (Eq 43 has no reach beyond h)."""
    a = np.asarray(points, np.float64).reshape(-1, 3)
    lo, hi = a.min(axis=0), a.max(axis=0)
    return (lo + hi) / 2, float(np.linalg.norm(hi - lo) / 2 + margin)


def frame_camera(points, margin, view=(0.0, 0.0, 1.0), fov_y_degrees=40.0, **camera):
    """A Camera looking along -view at the bounding sphere of `points`
    (grown by `margin`), far enough back that the sphere fills the view
    with 5 % to spare. Other keywords go to Camera."""
    centre, rad = bounding_sphere(points, margin)
    v = np.asarray(view, np.float64)
    v = v / (np.linalg.norm(v) or 1.0)
    dist = rad / math.tan(math.radians(fov_y_degrees) / 2) * 1.05
    eye = centre + v * dist
    if not np.any(np.float32(eye).astype(np.float64) - np.float32(centre)):
        # the library's camera check (csrc/render.c sp__check_camera), on the float32 struct it gets
        raise InvalidArgumentError(
            f"camera: eye and target coincide in float32: the atoms' bounding sphere (centre "
            f"{tuple(float(c) for c in centre)}, radius {rad:g}) framed from {dist:g} away, less than the float32 "
            f"spacing at {float(np.abs(centre).max()):g} from the origin")
    return Camera(eye=tuple(eye), target=tuple(centre), fov_y_degrees=fov_y_degrees, **camera)

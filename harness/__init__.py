"""harness: the Python side of libsurfpart.

Layers, bottom up:
  _lib      the ctypes bindings of csrc/surfpart.h and nothing else
  errors    exceptions that carry the library's code and message
  gl        Context, Texture, Program: NumPy in and out, context managers
  atoms, hash_grid, reference, measures, compare, golden, ...  (see README)
"""
from .errors import SurfpartError  # noqa: F401

__all__ = ["SurfpartError"]

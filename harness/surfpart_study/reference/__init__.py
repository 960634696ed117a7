"""Float64 NumPy re-implementations of the thesis' equations, independent of
the library: what the GPU and C paths are tested and measured against.

  equations  kernels (Eq 19-21), F and its gradient (Eq 43), the constraint
             step (Eq 36-38 with the ERRATA fixes), repulsion and density
             (Eq 45-47), dispersion (Eq 48)
  approx     the approximations of 3.8: AMA (Eq 54-55), multipole moments
             (Eq 56-75)
  hash       Eq 52-53 exactly, in float32 step by step, and the uint32 option

`from surfpart_study import reference as ref` gives the names of
`equations` directly (ref.field, ref.constraint_step, ...).
"""
from .equations import *  # noqa: F401,F403
from .equations import __all__  # noqa: F401

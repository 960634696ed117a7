"""Where the repository's files are: the library and its header, the
shaders, the shipped scenes. The package lives in the repository's harness/ (an
editable install, `make`), so these are found beside it."""
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]      # the repository (harness/surfpart/..)
HEADER = ROOT / "csrc" / "surfpart.h"           # the C API (result codes are read from it)
LIBRARY = ROOT / "build" / "libsurfpart.so"     # `make` builds it; $SURFPART_LIB overrides
GLSL = ROOT / "glsl"                            # one shader per pass, shared pieces included
SCENES = ROOT / "scenes"                        # the shipped scenes

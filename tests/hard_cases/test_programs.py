"""Shader programs built from the wrong files (found by tests/study/test_fuzz_api.py).

Mesa 22.3's llvmpipe reads freed memory in glLinkProgram when one stage was
compiled from the other stage's source (AddressSanitizer: heap-use-after-free
in swrast_dri.so under sp_program_create, shader.c's LinkProgram); without
ASan the process crashes some of the time, later. sp_program_create passed
such pairs on to GL (BUG-MESA-LINK); it now refuses a stage file whose
suffix is not the stage's. The check runs in a child process, since a
regression would corrupt the process it happens in."""
import sys
import textwrap

import subproc
from surfpart import _lib

CHILD = textwrap.dedent("""
    import ctypes as C, sys
    from surfpart import _lib
    from surfpart import errors
    from surfpart.gl import Context
    ctx = Context()
    out = C.c_void_p()
    for _ in range(50):
        rc = _lib.fn("sp_program_create")(ctx.handle, b"constraint.frag", b"fullscreen.vert", None,
                                          C.byref(out))
        _lib.fn("sp_program_destroy")(out)
        if rc == 0:
            sys.exit("accepted a fragment shader as the vertex stage")
        try:
            _lib.raise_for(rc)
        except errors.InvalidArgumentError:
            continue            # refused before GL: what the fix should do
        except errors.SurfpartError as exc:
            sys.exit(f"reached GL: {exc}")
    print("ok")
""")


# Fixed: sp_program_create refuses a stage file with the other stage's suffix.
def test_swapped_stages_are_refused_before_gl(ctx):
    r = subproc.run([sys.executable, "-c", CHILD], cwd=_lib.ROOT, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == "ok", (r.returncode, r.stdout, r.stderr[-2000:])

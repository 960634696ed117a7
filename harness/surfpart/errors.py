"""Exceptions raised for the library's result codes (csrc/surfpart.h).

Each code has one class; the classes for bad input also derive from
ValueError, so callers may catch either.
"""


class SurfpartError(Exception):
    """A libsurfpart call failed. `code` is the sp_result value, `name` its
    enum name, and str(exc) the library's message."""

    code = -1
    name = "SP_ERR_UNKNOWN"

    def __init__(self, message, code=None, name=None):
        super().__init__(message)
        if code is not None:
            self.code = code
        if name is not None:
            self.name = name


class UsageError(ValueError):
    """Invalid input on the command line or in a call that is not the C
    library's (exit code 2 on the command line)."""


class InvalidArgumentError(SurfpartError, ValueError):
    """SP_ERR_INVALID_ARGUMENT: NULL, NaN, negative or wrong kind."""


class OutOfRangeError(SurfpartError, ValueError):
    """SP_ERR_OUT_OF_RANGE: a number outside its documented bound."""


class BackendUnavailableError(SurfpartError, RuntimeError):
    """SP_ERR_BACKEND_UNAVAILABLE: no requested backend could be started."""


class GLError(SurfpartError, RuntimeError):
    """SP_ERR_GL: OpenGL reported an error."""


class ShaderError(SurfpartError, RuntimeError):
    """SP_ERR_SHADER: a shader failed to load, compile or link."""


class FramebufferError(SurfpartError, RuntimeError):
    """SP_ERR_FRAMEBUFFER: an incomplete framebuffer."""


class OutOfMemoryError(SurfpartError, MemoryError):
    """SP_ERR_OUT_OF_MEMORY."""


class IOFailure(SurfpartError, OSError):
    """SP_ERR_IO: a file could not be read."""


class LimitError(SurfpartError, ValueError):
    """SP_ERR_LIMIT: a size beyond a GL limit such as GL_MAX_TEXTURE_SIZE."""


class StateError(SurfpartError, RuntimeError):
    """SP_ERR_STATE: not valid in the object's current state."""


BY_NAME = {
    "SP_ERR_INVALID_ARGUMENT": InvalidArgumentError,
    "SP_ERR_OUT_OF_RANGE": OutOfRangeError,
    "SP_ERR_BACKEND_UNAVAILABLE": BackendUnavailableError,
    "SP_ERR_GL": GLError,
    "SP_ERR_SHADER": ShaderError,
    "SP_ERR_FRAMEBUFFER": FramebufferError,
    "SP_ERR_OUT_OF_MEMORY": OutOfMemoryError,
    "SP_ERR_IO": IOFailure,
    "SP_ERR_LIMIT": LimitError,
    "SP_ERR_STATE": StateError,
}

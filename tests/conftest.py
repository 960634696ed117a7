"""Shared fixtures. The backend under test is $SURFPART_BACKEND (make test
runs the suite once per backend, in separate processes). A backend whose
library is absent makes the GL tests skip with the reason; a wrong result
fails."""
import os

import pytest

from surfpart import errors
from surfpart.gl import Context


def pytest_addoption(parser):
    parser.addoption("--update-goldens", action="store_true", default=False,
                     help="rewrite golden images instead of comparing (explicit only)")


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: long-running (skipped under the sanitizer run)")


def backend_name():
    return os.environ.get("SURFPART_BACKEND", "egl") or "egl"


_session_ctx = None
_session_error = None


def _get_session_ctx():
    global _session_ctx, _session_error
    if _session_ctx is None and _session_error is None:
        try:
            _session_ctx = Context(backend=backend_name(), debug=True)
        except errors.BackendUnavailableError as exc:
            _session_error = str(exc)
    return _session_ctx


@pytest.fixture(scope="session")
def ctx():
    """One context for the whole session (the moderngl test shape)."""
    c = _get_session_ctx()
    if c is None:
        pytest.skip(f"backend {backend_name()} unavailable: {_session_error}")
    yield c


@pytest.fixture
def fresh_ctx():
    """A context of its own, for tests that count objects or break state."""
    try:
        c = Context(backend=backend_name(), debug=True)
    except errors.BackendUnavailableError as exc:
        pytest.skip(f"backend {backend_name()} unavailable: {exc}")
    yield c
    c.release()


@pytest.fixture(autouse=True)
def _no_gl_error(request):
    """GL reports no error before and after each test that uses a context."""
    uses = "ctx" in request.fixturenames
    if uses and _session_ctx is not None:
        _session_ctx.check("before test")
    yield
    if uses and _session_ctx is not None:
        _session_ctx.check("after test")


def pytest_sessionfinish(session, exitstatus):
    global _session_ctx
    if _session_ctx is not None:
        _session_ctx.release()
        _session_ctx = None


@pytest.fixture(scope="session")
def rest_atoms():
    """The thesis' default fluid: 100 atoms relaxed to rest (3.7.1)."""
    from surfpart.atoms import default_rest_atoms
    return default_rest_atoms(seed=0, count=100)

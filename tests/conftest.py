"""Shared fixtures. The backend under test is $SURFPART_BACKEND (make test
runs the suite once per backend, in separate processes). A backend whose
library is absent makes the GL tests skip with the reason; a wrong result
fails.

The `gl` marker: every test that reaches a GL context carries it (added at
collection: a context fixture in its closure, or a name in its own or its
fixtures' source that makes or asks for one, GL_SOURCE), so a second
backend runs only those (`pytest -m gl`; make test). That the marker is
right is checked where it matters: a test without it that creates a
context or starts a child process (which could) fails."""
import contextlib
import functools
import inspect
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from surfpart import errors
from surfpart.atoms import default_rest_atoms
from surfpart.gl import Context
from surfpart.spatial_hash import SpatialHash
from surfpart.surface import Surface


def pytest_addoption(parser):
    parser.addoption("--update-goldens", action="store_true", default=False,
                     help="rewrite golden images instead of comparing (explicit only)")


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: long-running (skipped under the sanitizer run)")
    config.addinivalue_line("markers", "gl: reaches a GL context (the only tests a second backend runs)")


GL_FIXTURES = {"ctx", "fresh_ctx", "settled"}
# what makes a context, asks for the backend or starts a child (which may make one)
GL_SOURCE = re.compile(r"\bContext\(|backend_name|SURFPART_BACKEND|open_context|\bPipeline\(|\bsubproc\b|sys\.executable"
                       r"|\bcli\.main\b|\brun_scene\b")


@functools.lru_cache(maxsize=None)
def _source(obj):
    try:
        return inspect.getsource(obj)
    except (OSError, TypeError):
        return ""


def uses_gl(item):
    """Whether the test `item` reaches a GL context: a context fixture in its
    closure, the gl marker, or GL_SOURCE in its function or its fixtures."""
    if item.get_closest_marker("gl") or GL_FIXTURES & set(getattr(item, "fixturenames", ())):
        return True
    funcs = [getattr(item, "function", None)]
    info = getattr(item, "_fixtureinfo", None)
    for defs in (info.name2fixturedefs.values() if info else ()):
        funcs += [d.func for d in defs if not d.func.__module__.startswith(("_pytest", "pytest"))]
    return any(_reaches_gl(f) for f in funcs if f is not None)


@functools.lru_cache(maxsize=None)
def _reaches_gl(func, depth=4):
    """GL_SOURCE in func's source or in a test-suite function it names
    (module-level helpers, a few calls deep)."""
    if GL_SOURCE.search(_source(func)):
        return True
    if depth == 0:
        return False
    names, codes = set(), [getattr(func, "__code__", None)]
    while codes:
        c = codes.pop()
        if c is not None:
            names.update(c.co_names)
            codes += [k for k in c.co_consts if inspect.iscode(k)]
    glob = getattr(func, "__globals__", {})
    for n in names:
        f = glob.get(n)
        if inspect.isclass(f):
            f = f.__init__
        if inspect.isfunction(f) and f is not func and _in_tests(f) and _reaches_gl(f, depth - 1):
            return True
    return False


TESTS = os.path.dirname(os.path.abspath(__file__))


def _in_tests(func):
    return os.path.abspath(inspect.getsourcefile(func) or "").startswith(TESTS)


@pytest.hookimpl(tryfirst=True)    # before -m deselects by the marker
def pytest_collection_modifyitems(config, items):
    for item in items:
        if uses_gl(item):
            item.add_marker(pytest.mark.gl)


_made = {"contexts": 0, "children": 0}


def _counting(cls, key, counts=lambda *a, **kw: True):
    init = cls.__init__

    @functools.wraps(init)
    def counted(self, *a, **kw):
        if counts(*a, **kw):
            _made[key] += 1
        return init(self, *a, **kw)
    cls.__init__ = counted


def _may_reach_gl(args=None, *rest, **kw):
    """A child that may make a context: Python or the surfpart command (a
    compiler or a shell tool cannot)."""
    cmd = kw.get("args", args)
    first = cmd if isinstance(cmd, (str, bytes, os.PathLike)) else (cmd[0] if cmd else "")
    name = os.path.basename(os.fsdecode(first)).split()[0] if first else ""
    return name.startswith(("python", "surfpart")) or os.fsdecode(first) == sys.executable


_counting(Context, "contexts")
_counting(subprocess.Popen, "children", _may_reach_gl)


@pytest.fixture(autouse=True)
def _gl_marker_holds(request):
    """A test without the gl marker makes no context and starts no child:
    else the second backend would skip a test that reaches GL."""
    if request.node.get_closest_marker("gl"):
        yield
        return
    before = dict(_made)
    yield
    grew = [k for k in _made if _made[k] > before[k]]
    assert not grew, (f"{request.node.nodeid} made {' and '.join(grew)} without the gl marker: "
                      "mark it @pytest.mark.gl (tests/conftest.py)")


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
    return default_rest_atoms(seed=0, count=100)


# ---------------------------------------------------------------- shared set-ups

@contextlib.contextmanager
def settled_surface(ctx, atoms, particle_count, seed=1, steps=0, **surface_kw):
    """The set-up of the thesis' test program (3.7.1-3.7.2): a surface of
    `particle_count` particles over the default hash (method A, 6067
    buckets, cell 1.5, built once: static atoms), seeded on `atoms` and
    stepped `steps` times. Surface and hash are released on leaving."""
    with SpatialHash(method="A", hash_size=6067, cell_size=1.5) as h:
        h.build(atoms)
        s = Surface(ctx, particle_count=particle_count, hash_method="A", **surface_kw)
        try:
            s.set_hash(h)
            s.seed(atoms, seed=seed)
            if steps:
                s.step(steps)
            yield s
        finally:
            s.release()


@pytest.fixture
def settled(ctx):
    """settled(atoms, particle_count, seed=1, steps=0, **surface_kw): a
    settled_surface on the session context, as a context manager."""
    return functools.partial(settled_surface, ctx)


def random_scene(seed=0, m=40, n=3000, spread=6.0, speed=2.0, near=(0.3, 2.95), jitter=0.5):
    """Random atoms in [-spread, spread]^3 with velocities (normal, sigma
    speed), n particles near them (a random atom's sphere at a distance
    uniform in `near`: some on, some off the surface) and a repulsion
    vector per particle (normal, sigma jitter); float32, seeded."""
    rng = np.random.default_rng(seed)
    atoms = rng.uniform(-spread, spread, (m, 3)).astype(np.float32)
    vel = rng.normal(0, speed, (m, 3)).astype(np.float32)
    k = rng.integers(0, m, n)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    p = (atoms[k] + d * rng.uniform(*near, (n, 1))).astype(np.float32)
    prep = rng.normal(0, jitter, (n, 3)).astype(np.float32)
    return atoms, vel, p, prep

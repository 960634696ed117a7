"""Shared helpers of the hard-case tests: a surface over a hash of given
atoms, stepped with the invariants of surfpart_study.longrun checked after every
step."""
import numpy as np

from surfpart_study import reference as ref
from surfpart.spatial_hash import SpatialHash
from surfpart_study.longrun import assert_invariants, check_invariants, read_state, status_of, surface_params
from surfpart.surface import Surface

__all__ = ["make_hash", "Run", "run_steps", "lone_atom_radius", "read_state", "status_of",
           "check_invariants", "assert_invariants", "surface_params", "run_child"]

CELLS = {"A": (1.5, 6067), "A_culled": (1.5, 6067), "B": (6.0, 2029)}


def make_hash(atoms, vel=None, method="A", cell=None, size=None, radius=3.0, offset=0.0,
              hash_function="float"):
    c0, s0 = CELLS[method]
    h = SpatialHash(method=method, hash_size=size or s0, cell_size=cell or c0, radius=radius,
                    offset=offset, hash_function=hash_function)
    h.build(np.asarray(atoms, np.float32).reshape(-1, 3),
            None if vel is None else np.asarray(vel, np.float32).reshape(-1, 3))
    return h


class Run:
    """A surface over a hash of `atoms` (optionally moving), particles written
    or seeded. step(n) checks the invariants after every step and keeps the
    states."""

    def __init__(self, ctx, atoms, particles=None, vel=None, method="A", cell=None, size=None,
                 seed=1, count=None, repulsion=None, hash_radius=None, **surface_kw):
        self.ctx = ctx
        self.atoms = np.asarray(atoms, np.float32).reshape(-1, 3)
        self.vel = (np.zeros_like(self.atoms) if vel is None
                    else np.asarray(vel, np.float32).reshape(-1, 3))
        n = count if particles is None else len(np.asarray(particles).reshape(-1, 3))
        self.surface = Surface(ctx, particle_count=n, hash_method=method, **surface_kw)
        self.params = surface_params(self.surface)
        self.method, self.cell, self.size = method, cell, size
        self.hash_radius = hash_radius or self.params.h
        self.hash = make_hash(self.atoms, self.vel, method, cell, size, radius=self.hash_radius,
                              hash_function=surface_kw.get("hash_function", "float"))
        self.surface.set_hash(self.hash)
        if particles is None:
            self.surface.seed(self.atoms, seed=seed)
        else:
            self.surface.write(np.asarray(particles, np.float32).reshape(-1, 3))
        self.repulsion = repulsion     # the repulsion limit R of the speed bound, or None
        self.states = []
        self.invariants = []

    def move_atoms(self, dt):
        """Atoms advance by vel * dt; the hash is rebuilt and uploaded."""
        self.atoms = (self.atoms + self.vel * np.float32(dt)).astype(np.float32)
        self.hash.build(self.atoms, self.vel)
        self.surface.set_hash(self.hash)

    def step(self, n=1, moving=False, **inv_kw):
        for _ in range(n):
            if moving:
                self.move_atoms(self.params.dt)
            self.surface.step(1)
            st = read_state(self.surface)
            inv = assert_invariants(self.surface, self.atoms, self.vel, self.params,
                                    self.repulsion, state=st, residual=False, **inv_kw)
            self.states.append(st)
            self.invariants.append(inv)
        return self.states[-1]

    def last(self):
        st = self.states[-1]
        return {"position": st["position"][:, :3], "status": status_of(st["position"][:, 3]),
                "velocity": st["velocity"][:, :3], "F": st["velocity"][:, 3],
                "normal": st["normal"][:, :3], "grad_norm": st["normal"][:, 3],
                "repulsion": st["repulsion"][:, :3], "sigma": st["repulsion"][:, 3]}

    def residual(self, positions=None):
        p = self.last()["position"] if positions is None else positions
        return ref.residual(p, self.atoms, self.params)

    def release(self):
        self.surface.release()
        self.hash.release()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()


def run_steps(ctx, atoms, particles, steps=3, **kw):
    """The last state (as Run.last) after `steps` checked steps."""
    with Run(ctx, atoms, particles, **kw) as r:
        r.step(steps)
        return r.last()


def lone_atom_radius(h=3.0, T=0.05, n=1):
    """The surface F = T of n coincident atoms with c = 1 / W_poly6(0, h):
    n (1 - r^2 / h^2)^3 = T, r = h sqrt(1 - (T / n)^(1/3))."""
    return h * np.sqrt(1.0 - (T / n) ** (1.0 / 3.0))


def run_child(code, timeout=120):
    """Runs `code` in a fresh Python process (the environment passes on, so
    under make test-asan the child is sanitized too) and returns
    (returncode, stdout, stderr). For bugs that crash or hit undefined
    behaviour in C: the sanitizers abort the process they run in."""
    import sys
    import subproc
    from surfpart import _lib
    r = subproc.run([sys.executable, "-c", code], cwd=_lib.ROOT, timeout=timeout)
    return r.returncode, r.stdout, r.stderr

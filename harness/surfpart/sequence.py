"""Atom frames: a scene's SPH atoms written one file per frame,
and a folder (or pattern) of such files played back as one run.

    write_atom_frames(load_scene("scenes/dam_break.toml"), "out/dam_break")   # atoms_0000.vtk, ...
    scene = sequence_scene("out/dam_break", particle_radius=0.025)           # a Scene that plays them

Velocities of a played sequence (frame_velocities): the surface clock runs
scene.steps_per_frame steps of surface.dt per frame, and the atom
velocities the constraint pass reads (Eq 36-38) are in units of that clock:
either the files' own velocities times frame_time / (surface time per
frame), or the displacement since the previous frame over the surface time
per frame. Atoms are matched between frames by their ids where both files
carry them, else by index when the counts agree; an atom with no match
(new, from an emitter) gets zero velocity.
"""
import math
import os
import sys
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from . import droplets, io, params, sizing, spatial_hash, sph_scale
from .atoms import Atoms
from .scene import SPH_EFFECTS, SceneError, atom_frame, initial_atoms, parse_scene


def atoms_for_scene(scene, positions, velocities):
    """The SPH object (csrc/atoms.c) for the scene's atom effects, or None
    when none is on."""
    fx = scene.effects
    on = [e for e in SPH_EFFECTS if e in fx]
    if not on:
        return None
    a = scene.atoms
    kw = {k: a[k] for k in ("kernel_radius", "rest_density", "mass", "stiffness", "viscosity", "dt")}
    if a["integrator"] == "semi_implicit":
        kw["integrator"] = 1
    if "gravity" in fx:
        kw["gravity"] = fx["gravity"]["g"]
    if "walls" in fx:
        kw["box_min"] = fx["walls"]["box_min"]
        kw["box_max"] = fx["walls"]["box_max"]
        kw["wall_stiffness"] = fx["walls"]["stiffness"]
    if "bullet" in fx:
        b = fx["bullet"]
        # start_frame: the C bullet's clock starts with the atoms, so a
        # later start is the same flight begun further back
        t0 = b["start_frame"] * scene.atom_dt * scene.atom_steps_per_frame
        kw["bullet_position"] = [p - v * t0 for p, v in zip(b["position"], b["velocity"])]
        kw["bullet_velocity"] = b["velocity"]
        kw["bullet_radius"] = b["radius"]
    return Atoms(positions, velocities, effects=set(on), **kw)


# ---------------------------------------------------------------- writing

def write_atom_frames(scene, out, fmt=".vtk", frames=None, progress=False, binary=True):
    """Runs only the scene's atoms (no GL) and writes frame 0 (the initial
    atoms) and every later frame after scene.atom_steps_per_frame SPH steps
    as out/atoms_NNNN<fmt>, with velocities (world units per second of the
    simulation) and ids 0..N-1. Returns the paths written."""
    fmt = fmt if fmt.startswith(".") else "." + fmt
    if fmt not in io.WRITABLE:
        raise SceneError(f"--format {fmt}: must be one of {', '.join(io.WRITABLE)}")
    if "scripted_motion" in scene.effects:
        raise SceneError(f"{scene.path}: effects.scripted_motion: atom frames are written for the SPH "
                         f"effects only ({', '.join(SPH_EFFECTS)})", scene.path, "effects.scripted_motion")
    n = scene.frames if frames is None else int(frames)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    x, v = initial_atoms(scene)
    ids = np.arange(len(x), dtype=np.int64)
    sim = atoms_for_scene(scene, x, v)
    bar = _bar(progress, n, scene.name)
    paths = []
    try:
        for f in range(n):
            if f > 0 and sim is not None:
                sim.step(scene.atom_steps_per_frame)
                x, v = sim.positions, sim.velocities
            p = out / f"atoms_{f:04d}{fmt}"
            io.write_points(p, x, v, ids, binary=binary)
            paths.append(p)
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
        if sim is not None:
            sim.release()
    return paths


def _bar(progress, total, name):
    if not progress:
        return None
    from tqdm import tqdm     # noqa: PLC0415 (an optional display, imported only when asked)
    return tqdm(total=total, unit="frame", desc=name, file=sys.stderr)


# ---------------------------------------------------------------- playing

def sequence_scene(path, particle_radius=None, overrides=None, base_dir=None):
    """A Scene that plays the atom files of a folder (or a {frame} pattern,
    or one file) with the surface-particle defaults below; any key can be
    overridden ({"surface.particle_count": 16384, ...})."""
    path = os.path.abspath(os.fspath(path))
    ov = dict(overrides or {})
    if particle_radius is not None:
        ov["atoms.particle_radius"] = float(particle_radius)
    r = ov.get("atoms.particle_radius")
    ov.setdefault("hash.method", SCALE_HASH_METHOD)
    if r is None:
        raise SceneError(f"{path}: atoms.particle_radius: give the simulation's particle radius "
                         f"(--particle-radius R): it sets the sizes of the surface", path,
                         "atoms.particle_radius")
    text = SEQUENCE_SCENE.replace("@FILE@", path.replace("\\", "\\\\").replace('"', '\\"'))
    base = base_dir or os.path.dirname(path)
    sc = parse_scene(text, path=path, overrides=ov, base_dir=base)
    extra = {}
    if "surface.droplet_weight" not in ov:
        # the droplet rule (N-DROPLET): set before surface_counts, whose area it changes
        sc.surface["droplet_weight"] = extra["surface.droplet_weight"] = droplet_weight(sc)
    if "scene.quality_every" not in ov:
        extra["scene.quality_every"] = QUALITY_EVERY if sc.frames > 1 else 0
    if "surface.particle_count" not in ov:
        counts = surface_counts(sc)
        extra["surface.particle_count"] = counts["budget"]
        if counts["budget"] > counts["count"]:     # the area changes: the adaptive count follows it
            # (with the scene's gather search: its densities sum the front-most neighbours only,
            # N-NEIGH-GATHER, so the count runs higher than the scatter's; on the dam break that
            # covered more of splashsurf's mesh in less time, docs/SPH_SPEED.md, section The played dam break)
            text += ADAPT_SCENE.replace("@COUNT@", str(counts["count"]))
    if not extra:
        return sc
    return parse_scene(text, path=path, overrides={**ov, **extra}, base_dir=base)


def droplet_weight(scene):
    """alpha of the droplet rule (DEVIATIONS N-DROPLET) for a scene at a
    particle radius: DROPLET_PER_LONE x droplets.lone_weight at the scene's
    h / r and T (0.0, off, when h is no larger than splashsurf's lone
    droplet or T makes alpha <= 1)."""
    s, r = scene.surface, scene.atoms["particle_radius"]
    try:
        alpha = DROPLET_PER_LONE * droplets.lone_weight(s["radius"] / r, s["threshold"], s.get("kernel", "poly6"))
    except ValueError:
        return 0.0
    return alpha if alpha > 1.0 else 0.0


def field_atoms(scene, positions, velocities=None):
    """The atoms F is made of (droplets.with_droplets at the scene's
    surface.droplet_weight; the given arrays when it is off): (positions,
    velocities, copies added)."""
    alpha = scene.surface.get("droplet_weight", 0.0)
    if not alpha > 1.0 or len(positions) == 0:
        return positions, velocities, 0
    x, v, k = droplets.with_droplets(positions, velocities, scene.surface["radius"], alpha,
                                     scene.surface.get("kernel", "poly6"))
    return x, v, int(len(x) - len(positions))


def count_for_area(area, r):
    """The particle count of the count rule (DEVIATIONS N-COUNT-AREA): n
    particles at the even spacing d = SPACING_PER_R r cover the area A,
    A = n (sqrt(3) / 2) d^2, within [MIN_COUNT, MAX_COUNT]."""
    d = SPACING_PER_R * float(r)
    n = int(math.ceil(2.0 * float(area) / (math.sqrt(3.0) * d * d)))
    return int(min(max(n, MIN_COUNT), MAX_COUNT))


def surface_counts(scene):
    """The count rule for a sequence scene: {"count": frame 0's count,
    "budget": the most of frames 0, the middle and the last (a changing
    surface: the adaptive count's budget, with BUDGET_MARGIN), "areas",
    "spacing"}. The areas come from surfpart.sizing.surface_mesh at the
    grid the pipeline uses (its cache serves the pipeline's own call)."""
    a, s = scene.atoms, scene.surface
    r = a["particle_radius"]
    h = s["radius"]
    grid = h / sizing.SCALE_VOXELS_PER_RADIUS
    frames = [0]
    if a.get("sequence") and scene.frames > 1:
        frames = sorted({0, (scene.frames - 1) // 2, scene.frames - 1})
    areas = []
    for f in frames:
        x = atom_frame(scene, f) if a.get("sequence") else initial_atoms(scene)[0]
        x = field_atoms(scene, np.ascontiguousarray(x, np.float32))[0]
        areas.append(sizing.surface_mesh(x, h, s["threshold"], None,
                                         s.get("kernel", "poly6"), grid)[2] if len(x) else 0.0)
    count = count_for_area(areas[0], r)
    most = count_for_area(max(areas), r)
    budget = count if most <= count else min(int(math.ceil(most * BUDGET_MARGIN)), MAX_COUNT)
    return {"count": count, "budget": budget, "areas": dict(zip(frames, areas)),
            "spacing": SPACING_PER_R * r}


# The scene `surfpart run FOLDER` plays: constraint and repulsion on, the
# run report measured, static camera framing of frame 0's atoms.
SEQUENCE_SCENE = """
[scene]
description = "an atom-file sequence played with temporal coherence"
steps_per_frame = 3               # constraint steps a frame, each also spreading the particles (repulsion):
distribution_steps_per_frame = 3  # the played dam break's coverage of splashsurf's mesh (N-SEQ-DIST, docs/SPH_SPEED.md)
settle_steps = 0                  # the seeds start on F = T's mesh, spread (N-SEED-MESH): frame 0's steps project them
atom_steps_per_frame = 0
quality_every = 0                 # set by sequence_scene: QUALITY_EVERY for a sequence, 0 for one file

[atoms]
shape = "file"
file = "@FILE@"

[surface]
particle_count = 65536      # sequence_scene sets the count rule's (N-COUNT-AREA) unless given
feedback = 20.0             # phi dt = 1: a Newton step of Eq 33 (the thesis' phi = 8 at dt = 0.05 is 0.4)
reseed_lost = true

[camera]
eye = [1.0, 0.8, 1.6]
width = 640
height = 480

[effects.constraint]

[effects.repulsion]
search = "gather"                 # N-NEIGH-GATHER: a third of the scatter search's time, as even here (docs/SPH_SPEED.md)
"""


# The adaptive count for a surface whose area changes over the sequence (N-ADAPT-1):
# the budget is surface.particle_count, frame 0 starts with @COUNT@ alive.
ADAPT_SCENE = """
[effects.probes]
adapt = true
initial_count = @COUNT@
"""

# The count rule (DEVIATIONS N-COUNT-AREA): the even spacing d in units of the
# particle radius r, chosen by bench splashsurf's spacing sweep (docs/SPH_SPEED.md).
SPACING_PER_R = 1.25
MIN_COUNT, MAX_COUNT = 256, 1 << 20
BUDGET_MARGIN = 1.25        # the adaptive budget over the largest sampled frame's count
# the droplet rule (DEVIATIONS N-DROPLET): alpha over the lone-droplet weight
# droplets.lone_weight (3.52 at h = 4 r), chosen by the droplet sweep (docs/SPH_SPEED.md)
DROPLET_PER_LONE = 1.1
# the hash of a played simulation (bench hash_scale, N-HASH-SCALE): A_culled at cell 3 h / 4
SCALE_HASH_METHOD = "A_culled"
QUALITY_EVERY = 25          # a played sequence measures coverage, evenness, residual every 25 frames and the last

SURFACE_ATOM_FRACTION = 0.75   # fewer neighbours than this x the 90th percentile: a surface atom


def _surface_atom_indices(tree, x, radius):
    """The atoms near the fluid's surface: fewer neighbours within `radius`
    than 0.75 of the 90th percentile count (on the lattice of spacing 2 r
    with radius 4 r: 33 inside, about 21 in the top layer, 27 in the one
    below it)."""
    counts = tree.query_ball_point(x, radius, return_length=True)
    return np.flatnonzero(counts < SURFACE_ATOM_FRACTION * np.percentile(counts, 90))


def surface_seeds(positions, radius, count, r, seed=1):
    """Starting points for `count` particles on a volume of SPH atoms
    (DEVIATIONS N-SEED-SURFACE): each at a random surface atom
    (surface_atoms), moved out along the atom's outward direction (away from
    its neighbours' centre) by the slab's iso height (0.97 r for the default
    sizes) and sideways by up to one spacing, so that the constraint starts
    next to the iso-surface. Seeded; float32 (count, 3)."""
    x = np.asarray(positions, np.float64)
    if len(x) < 8:
        return None
    tree = cKDTree(x)
    idx = _surface_atom_indices(tree, x, radius)
    if len(idx) < 2:
        return None
    nb = tree.query_ball_point(x[idx], radius)
    out = np.array([x[i] - x[j].mean(axis=0) for i, j in zip(idx, nb)])
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    out = np.where(norm > 1e-12 * radius, out / np.where(norm > 0, norm, 1.0), 0.0)
    rng = np.random.default_rng(seed)
    k = rng.integers(0, len(idx), count)
    side = rng.normal(size=(count, 3))
    side -= (side * out[k]).sum(1, keepdims=True) * out[k]
    side *= (sph_scale.SPACING * r * np.sqrt(rng.random((count, 1)))
             / np.maximum(np.linalg.norm(side, axis=1, keepdims=True), 1e-30))
    z = sph_scale.slab_heights()[0] * r
    return (x[idx][k] + out[k] * z + side).astype(np.float32)


# The hash size rule (DEVIATIONS N-SCALE-1, docs/SPH_SPEED.md): at least
# this many buckets per grid cell the atoms' spheres touch, and of the next
# HASH_CANDIDATES primes from there the one whose Eq 53 puts those cells in
# the most distinct buckets (its collisions depend on h: 0-38 % among
# neighbouring primes on the dam break's cells)
BUCKETS_PER_CELL = 4
HASH_CANDIDATES = 16


def hash_size_for(position_sets, cell, reach):
    """Buckets for the spatial hash of these atoms: a prime of at least
    BUCKETS_PER_CELL times the most grid cells that any of the given frames'
    atoms touch with their spheres of radius `reach` (method A stores an
    atom in each); of the first HASH_CANDIDATES such primes the one with the
    fewest collisions of those cells (Eq 52-53 in the library's float
    arithmetic at the cells' centres, summed over the frames; the smallest
    prime on a tie)."""
    k = int(math.ceil(reach / cell))
    sets = []
    for x in position_sets:
        c = np.floor(np.asarray(x, np.float64) / cell).astype(np.int64)
        if not len(c):
            continue
        lo = c.min(axis=0)
        c = c - lo + k                                   # non-negative, one int64 key per cell
        dims = c.max(axis=0) + k + 1
        sets.append(_touched_cells(c, dims, k) + (lo - k))
    most = max([1] + [len(t) for t in sets])
    top = int(params.param("sp_hash_desc", "hash_size").max)
    centres = [((t + 0.5) * cell).astype(np.float32) for t in sets]
    best, h = None, _next_prime(BUCKETS_PER_CELL * most)
    for _ in range(HASH_CANDIDATES):
        if h > top:
            break
        collided = sum(len(q) - len(np.unique(spatial_hash.hash_indices(q, cell, 0.0, h))) for q in centres)
        if best is None or collided < best[0]:
            best = (collided, h)
        if collided == 0:
            break
        h = _next_prime(h + 1)
    return best[1] if best else top


DENSE_CELLS = 1 << 26       # _touched_cells: a boolean grid up to this many cells, else sorted keys


def _touched_cells(c, dims, k):
    """The cells within k cells (per axis) of the cells c (int64 (N, 3),
    inside [k, dims - k)), as int64 (M, 3) in the same coordinates: on a
    boolean grid, the cube's dilation axis by axis; past DENSE_CELLS cells,
    the unique keys of every cell plus offset."""
    if int(np.prod(dims)) <= DENSE_CELLS:
        g = np.zeros(tuple(int(d) for d in dims), bool)
        g[c[:, 0], c[:, 1], c[:, 2]] = True
        for ax in range(3):
            src = g.copy()
            lo = [slice(None)] * 3
            hi = [slice(None)] * 3
            for sh in range(1, k + 1):
                lo[ax], hi[ax] = slice(sh, None), slice(None, -sh)
                g[tuple(lo)] |= src[tuple(hi)]
                g[tuple(hi)] |= src[tuple(lo)]
        return np.argwhere(g).astype(np.int64)
    def unique_cells(cells):     # one int64 key per cell, back to cells
        key = np.unique((cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2])
        cz, rest = key % dims[2], key // dims[2]
        return np.stack([rest // dims[1], rest % dims[1], cz], 1).astype(np.int64)

    off = np.stack(np.meshgrid(*[np.arange(-k, k + 1)] * 3, indexing="ij"), -1).reshape(-1, 3)
    c = unique_cells(c)
    return unique_cells((c[:, None, :] + off[None, :, :]).reshape(-1, 3))


def _next_prime(n):
    n = max(2, int(n))
    while True:
        if n % 2 and all(n % p for p in range(3, int(math.isqrt(n)) + 1, 2)) or n == 2:
            return n
        n += 1


def frame_velocities(prev, cur, mode, frame_time, surface_frame_time):
    """Atom velocities for the frame `cur` (a dict of positions, velocities,
    ids) after `prev` (None for frame 0), in units of the surface clock.
    mode "none" (zero: the atoms rest between their jumps from file to
    file), "files", "differences" or "auto" (files when cur carries
    velocities and frame_time > 0, else differences). Returns (velocities float32 (N, 3), matched
    fraction: atoms whose velocity came from a file or a match)."""
    x = np.asarray(cur["positions"], np.float64)
    n = len(x)
    if mode == "none":
        return np.zeros((n, 3), np.float32), 1.0
    use_files = mode == "files" or (mode == "auto" and cur["velocities"] is not None and frame_time > 0)
    if use_files:
        if cur["velocities"] is None or frame_time <= 0:
            raise SceneError(f"{cur.get('path', 'frame')}: atoms.velocities_from = \"files\" needs velocities "
                             f"in every file and atoms.frame_time > 0")
        v = np.asarray(cur["velocities"], np.float64) * (frame_time / surface_frame_time)
        return v.astype(np.float32), 1.0
    v = np.zeros((n, 3))
    if prev is None:
        return v.astype(np.float32), 0.0
    xp = np.asarray(prev["positions"], np.float64)
    if cur["ids"] is not None and prev["ids"] is not None:
        order = np.argsort(prev["ids"])
        sid = prev["ids"][order]
        j = np.clip(np.searchsorted(sid, cur["ids"]), 0, max(len(sid) - 1, 0))
        hit = (sid[j] == cur["ids"]) if len(sid) else np.zeros(n, bool)
        src = order[j]
        v[hit] = (x[hit] - xp[src[hit]]) / surface_frame_time
        return v.astype(np.float32), float(hit.mean()) if n else 1.0
    if len(xp) == n:
        return ((x - xp) / surface_frame_time).astype(np.float32), 1.0
    return v.astype(np.float32), 0.0


def scene_hash_size(scene, positions, reach, cell):
    """hash_size_for the scene's atoms: frames 0, the middle one and the last
    of a sequence (a spreading fluid touches more cells later), else the
    initial atoms `positions`."""
    sets = [positions]
    if scene.atoms["sequence"]:
        last = scene.frames - 1
        sets += [atom_frame(scene, f) for f in sorted({last // 2, last}) if f > 0]
    return hash_size_for(sets, cell, reach)

"""Float64 quality measures, shared by the tests and the benchmarks.

Each measure states what it measures in terms of the thesis (van Kooten 2006):

* ``surface_residual``  how well particles satisfy the constraint F(p) = T
                        (Eq 27, Eq 43), as |F - T| / T, lost particles apart.
* ``density_evenness``  how even the particle density sigma (Eq 45) is: the
                        coefficient of variation and Eq 31 normalised by n^2.
* ``recall``            which fraction of the true neighbour pairs a search
                        found (the image-space search of 3.6.4 misses pairs by
                        design), with ``hidden_fraction`` / ``front_most`` for
                        the particles that are not front-most in their pixel.
* ``coverage``          which fraction of the surface F = T lies within a
                        radius of some particle (holes, 3.1), from
                        ``surface_samples`` (Newton projection onto F = T).

All of it runs on NumPy/SciPy only (no GL); the field is surfpart_study.reference's.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from surfpart_study import reference as ref
from surfpart_study.reference import SurfaceParams

__all__ = [
    "surface_residual", "density_evenness", "recall", "ortho", "clip_matrix",
    "front_most", "hidden_fraction", "surface_samples", "coverage", "tangential_speed", "density_at",
    "dispersion_change",
]


# =========================================================================== Eq 27

def surface_residual(particles, atoms, params: SurfaceParams = SurfaceParams(), tol=1e-3):
    """Statistics of |F(p) - T| / T (Eq 27 with F of Eq 43) over the particles that
    are not lost; a particle is lost where F(p) == 0 (no atom within h).

    Returns dict(mean, p99, max, frac_below, lost_frac, n, n_lost) where frac_below
    is the fraction of non-lost particles with residual < tol (default 1e-3) and the
    statistics are NaN if every particle is lost (or there are none)."""
    particles = np.asarray(particles, dtype=np.float64).reshape(-1, 3)
    n = particles.shape[0]
    F, _ = ref.field(particles, atoms, params.h, params.c, params.kernel)
    lost = F == 0.0
    res = np.abs(F[~lost] - params.T) / params.T
    nl = int(lost.sum())
    out = dict(n=n, n_lost=nl, lost_frac=(nl / n) if n else float("nan"))
    if res.size:
        out.update(mean=float(res.mean()), p99=float(np.percentile(res, 99)),
                   max=float(res.max()), frac_below=float(np.mean(res < tol)))
    else:
        out.update(mean=float("nan"), p99=float("nan"), max=float("nan"),
                   frac_below=float("nan"))
    return out


# =========================================================================== Eq 31

def density_evenness(sigma):
    """Evenness of the particle densities sigma_i (Eq 45).

    cv      std(sigma) / mean(sigma) (population std)
    E_norm  Eq 31 divided by n^2: sum_i sum_j (sigma_i - sigma_j)^2 / n^2, in O(n)
            via sum_i sum_j (s_i - s_j)^2 = 2 n sum s^2 - 2 (sum s)^2
            = 2 n sum (s - mean)^2, evaluated in the centred (cancellation-free)
            form, so E_norm = 2 var(sigma).
    Also mean, std and n."""
    s = np.asarray(sigma, dtype=np.float64).ravel()
    n = s.size
    if n == 0:
        nan = float("nan")
        return dict(cv=nan, E_norm=nan, mean=nan, std=nan, n=0)
    mean = float(s.mean())
    dev = s - mean
    ss = float(np.dot(dev, dev))
    std = float(np.sqrt(ss / n))
    E_norm = 2.0 * n * ss / (n * n)
    cv = std / mean if mean != 0.0 else float("inf") if std > 0 else float("nan")
    return dict(cv=cv, E_norm=E_norm, mean=mean, std=std, n=n)


def density_cv(positions, h_p, strength=1.0, sample=None, seed=0, status=None):
    """cv of the particle density sigma (Eq 45, float64, exact pair search)
    of `positions`: over all particles, or over a seeded subsample of
    `sample` of them, each summed against all particles. Lost particles
    (status 1) and non-finite positions are left out. Returns (cv, n_used)."""
    p = np.asarray(positions, np.float64).reshape(-1, 3)
    if status is not None:
        p = p[np.asarray(status) != 1]
    p = p[np.isfinite(p).all(axis=1)]
    n = len(p)
    if n < 2:
        return float("nan"), n
    if sample is None or n <= sample:
        _, sigma = ref.repulsion_density(p, h_p, strength)
        return float(density_evenness(sigma)["cv"]), n
    S = np.sort(np.random.default_rng(seed).choice(n, int(sample), replace=False))
    lists = cKDTree(p).query_ball_point(p[S], float(h_p) * (1 + 1e-9))
    rows = [np.c_[np.full(len(js), i), js] for i, js in zip(S, lists) if len(js)]
    pairs = np.vstack(rows).astype(np.int64) if rows else np.zeros((0, 2), np.int64)
    _, sigma = ref.repulsion_density_pairs(p, h_p, strength, pairs, directed=True)
    return float(density_evenness(sigma[S])["cv"]), len(S)


# =========================================================================== 3.6.4

def _pair_keys(pairs, base):
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    a = np.minimum(pairs[:, 0], pairs[:, 1])
    b = np.maximum(pairs[:, 0], pairs[:, 1])
    keep = a != b
    return np.unique(a[keep] * base + b[keep])


def recall(found_pairs, true_pairs):
    """The fraction of true pairs that were found. Both are (k, 2) integer arrays
    read as unordered pairs: (i, j) and (j, i) are the same pair, duplicates count
    once, (i, i) rows are ignored; found pairs that are not true pairs do not
    lower the result (this is recall, not precision). 1.0 when there are no true
    pairs."""
    fp = np.asarray(found_pairs, dtype=np.int64).reshape(-1, 2)
    tp = np.asarray(true_pairs, dtype=np.int64).reshape(-1, 2)
    if tp.size == 0:
        return 1.0
    if (fp.size and fp.min() < 0) or tp.min() < 0:
        raise ValueError("negative particle index")
    base = int(max(tp.max(), fp.max() if fp.size else 0)) + 1
    kt = _pair_keys(tp, base)
    if kt.size == 0:
        return 1.0
    kf = _pair_keys(fp, base)
    return float(np.isin(kt, kf, assume_unique=True).mean())


def ortho(left, right, bottom, top, near, far):
    """glOrtho's matrix as 16 float64 in OpenGL's column-major order (the layout
    glUniformMatrix4fv takes with transpose = GL_FALSE)."""
    l, r, b, t, n, f = map(float, (left, right, bottom, top, near, far))
    M = np.array([[2 / (r - l), 0, 0, -(r + l) / (r - l)],
                  [0, 2 / (t - b), 0, -(t + b) / (t - b)],
                  [0, 0, -2 / (f - n), -(f + n) / (f - n)],
                  [0, 0, 0, 1]], dtype=np.float64)
    return M.T.reshape(16).copy()


def clip_matrix(proj, layout="gl"):
    """The 4x4 matrix M with clip = M @ (x, y, z, 1).

    layout="gl" (default): proj holds 16 numbers in OpenGL's column-major memory
    order, element [col * 4 + row] (a (4, 4) array is read in that same memory
    order, i.e. proj[col][row]). layout="math": proj is M itself, proj[row][col]."""
    a = np.asarray(proj, dtype=np.float64)
    if a.size != 16:
        raise ValueError("a projection needs 16 numbers")
    if layout == "gl":
        return a.reshape(16).reshape(4, 4, order="F")
    if layout == "math":
        return a.reshape(4, 4)
    raise ValueError("layout must be 'gl' or 'math'")


def _resolution(resolution):
    if np.ndim(resolution) == 0:
        w = h = int(resolution)
    else:
        w, h = (int(v) for v in resolution)
    if w <= 0 or h <= 0:
        raise ValueError("resolution must be positive")
    return w, h


def front_most(particles, proj, resolution, layout="gl"):
    """Which particles pass 1 of the image-space search (3.6.4) stores.

    Each particle is drawn as a one-pixel point with the projection `proj`
    (see clip_matrix), a depth buffer cleared to 1 and GL_LESS, in index order.
    A particle outside the clip volume (-w <= x, y, z <= w), outside the
    viewport, or with window depth >= 1 is not stored; of the particles in one
    pixel the one with the least depth is stored, ties going to the lowest
    index (drawn first; GL_LESS rejects equal depths). Window coordinates:
    x_w = (ndc_x + 1) W / 2, pixel column floor(x_w) (likewise y), depth
    z_w = (ndc_z + 1) / 2.

    resolution: an int (square) or (width, height).
    Returns dict(pixel=(n,) int64 row * width + column or -1 when not drawn,
                 visible=(n,) bool drawn inside the viewport,
                 front=(n,) bool stored in its pixel)."""
    p = np.asarray(particles, dtype=np.float64).reshape(-1, 3)
    n = p.shape[0]
    W, H = _resolution(resolution)
    M = clip_matrix(proj, layout)
    clip = np.hstack([p, np.ones((n, 1))]) @ M.T
    w = clip[:, 3]
    inside = (w > 0) & np.all(np.abs(clip[:, :3]) <= w[:, None], axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ndc = clip[:, :3] / w[:, None]
    xw = (ndc[:, 0] + 1.0) * (W / 2.0)
    yw = (ndc[:, 1] + 1.0) * (H / 2.0)
    zw = (ndc[:, 2] + 1.0) * 0.5
    col = np.floor(np.where(inside, xw, -1.0)).astype(np.int64)
    row = np.floor(np.where(inside, yw, -1.0)).astype(np.int64)
    vis = inside & (col >= 0) & (col < W) & (row >= 0) & (row < H) & (zw < 1.0)
    pixel = np.where(vis, row * W + col, -1)
    front = np.zeros(n, dtype=bool)
    idx = np.nonzero(vis)[0]
    if idx.size:
        order = np.lexsort((idx, zw[idx], pixel[idx]))
        srt = idx[order]
        pix = pixel[srt]
        first = np.ones(srt.size, dtype=bool)
        first[1:] = pix[1:] != pix[:-1]
        front[srt[first]] = True
    return dict(pixel=pixel, visible=vis, front=front)


def hidden_fraction(particles, proj, resolution, layout="gl"):
    """The fraction of particles that pass 1 of the image-space search (3.6.4) does
    not store: not front-most in their pixel, or not drawn at all (outside the clip
    volume or viewport). These particles receive no repulsion force or density of
    their own from pass 2; see front_most for the exact rules."""
    f = front_most(particles, proj, resolution, layout)["front"]
    return float(1.0 - f.mean()) if f.size else 0.0


# =========================================================================== surface samples

def _project_newton(x, atoms, params, iters=60, tol=1e-10, max_move=None):
    """Newton iterations x <- x - (F - T) F^x / |F^x|^2 towards F = T, each move bounded
    by max_move (h / 4 by default). Returns (x, converged)."""
    x = np.array(x, dtype=np.float64, copy=True)
    h = float(params.h)
    T = float(params.T)
    max_move = 0.25 * h if max_move is None else float(max_move)
    active = np.ones(x.shape[0], dtype=bool)
    conv = np.zeros(x.shape[0], dtype=bool)
    failed = np.zeros(x.shape[0], dtype=bool)
    eps2 = params.grad_eps ** 2
    for _ in range(iters):
        ia = np.nonzero(active)[0]
        if ia.size == 0:
            break
        F, G = ref.field(x[ia], atoms, h, params.c, params.kernel)
        gg = np.einsum("nd,nd->n", G, G)
        r = F - T
        done = np.abs(r) <= tol * T
        bad = ~done & ((F == 0.0) | (gg < eps2))
        conv[ia[done]] = True
        failed[ia[bad]] = True
        go = ~done & ~bad
        step = np.zeros((ia.size, 3))
        step[go] = -(r[go] / gg[go])[:, None] * G[go]
        ln = np.sqrt(np.einsum("nd,nd->n", step, step))
        big = ln > max_move
        step[big] *= (max_move / ln[big])[:, None]
        x[ia[go]] += step[go]
        active[ia[done | bad]] = False
    return x, conv & ~failed


def surface_samples(atoms, params: SurfaceParams = SurfaceParams(), n=20000, seed=0,
                    iters=60, tol=1e-10, max_rounds=20):
    """Up to n points on the surface F = T (Eq 43 = T), float64, seeded.

    Candidates are drawn uniformly inside the atoms' spheres (an atom chosen
    uniformly, then a uniform point of its ball of radius h) and moved onto F = T
    by Newton iterations along the gradient (each move bounded by h/4); a
    candidate counts once |F - T| <= tol * T, and is discarded if it reaches
    F = 0 or a degenerate gradient or does not converge in `iters` steps. Rounds
    of candidates are drawn until n converge (or max_rounds). Returns an (k, 3)
    array, k <= n (k == n unless the surface is hard to reach).

    The samples cover the whole surface but are not exactly uniform in area
    (their density follows the projection of the volume samples)."""
    atoms = np.asarray(atoms, dtype=np.float64).reshape(-1, 3)
    n = int(n)
    if atoms.shape[0] == 0 or n <= 0:
        return np.zeros((0, 3))
    rng = np.random.default_rng(seed)
    h = float(params.h)
    got = []
    have = 0
    for _ in range(max_rounds):
        want = n - have
        k = max(64, int(1.3 * want) + 16)
        j = rng.integers(0, atoms.shape[0], size=k)
        d = rng.normal(size=(k, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        rad = h * rng.random(k) ** (1.0 / 3.0)
        x0 = atoms[j] + d * rad[:, None]
        x, ok = _project_newton(x0, atoms, params, iters=iters, tol=tol)
        x = x[ok][:want]
        got.append(x)
        have += x.shape[0]
        if have >= n:
            break
    return np.vstack(got) if got else np.zeros((0, 3))


def coverage(particles, atoms, params: SurfaceParams = SurfaceParams(), radius=1.0,
             n_samples=20000, seed=0):
    """The fraction of the surface F = T within `radius` of some particle.

    Samples the surface with surface_samples(atoms, params, n_samples, seed) and
    counts the samples whose nearest particle (k-d tree, float64) is at distance
    <= radius. Returns dict(fraction, n_samples) with n_samples the number of
    surface samples actually used (fraction is NaN if there are none; 0.0 if there
    are no particles)."""
    s = surface_samples(atoms, params, n_samples, seed)
    p = np.asarray(particles, dtype=np.float64).reshape(-1, 3)
    ns = int(s.shape[0])
    if ns == 0:
        return dict(fraction=float("nan"), n_samples=0)
    if p.shape[0] == 0:
        return dict(fraction=0.0, n_samples=ns)
    d, _ = cKDTree(p).query(s, k=1)
    return dict(fraction=float(np.mean(d <= float(radius))), n_samples=ns)


def neighbour_distances(x, h=7.0):
    """(mean nearest-neighbour distance, mean distance over all pairs closer
    than h) of the points x: the two readings of the thesis' 'average
    distance between two fluid atoms' (3.7.1, ERRATA)."""
    x = np.asarray(x, dtype=np.float64)
    d = np.sqrt(((x[:, None, :] - x[None, :, :]) ** 2).sum(-1))
    np.fill_diagonal(d, np.inf)
    nn = float(d.min(1).mean())
    iu = np.triu_indices(len(x), 1)
    pairs = d[iu]
    pairs = pairs[pairs < h]
    return nn, float(pairs.mean()) if pairs.size else float("nan")


def plane_particles(n_side=24, spacing=0.31, jitter=0.05, seed=0):
    """Particles on the plane z = 0 (jittered grid, |z| < 0.02), spaced so
    that none share a pixel of a 512-pixel position image facing the plane:
    the configuration where the image-space search of 3.6.4 finds every pair
    and is compared with the float64 brute force (Eq 45-46)."""
    rng = np.random.default_rng(seed)
    g = (np.arange(n_side) - n_side / 2) * spacing
    x, y = np.meshgrid(g, g)
    p = np.c_[x.ravel(), y.ravel(), np.zeros(x.size)]
    p[:, :2] += rng.uniform(-jitter, jitter, (len(p), 2))
    p[:, 2] = rng.uniform(-0.02, 0.02, len(p))
    return p.astype(np.float32)



# =========================================================================== 3.7.3-3.7.4: motion

def tangential_speed(p0, p1, normals, dt, status=None, drift=None):
    """Restlessness (3.7.3: a high repulsion force "makes particles restless"):
    the mean speed of the particles along the surface between two states,
    |(I - n n^T)(p1 - p0 - drift)| / dt per particle, n the unit normal at p0
    (the particle's own, from the constraint pass), drift the common motion
    (the atoms' mean displacement over the same dt; none by default).
    Particles lost (status 1) or non-finite in either state are left out.
    Returns dict(mean, median, p90, n) in units per second (NaN if none)."""
    a = np.asarray(p0, np.float64).reshape(-1, 3)
    b = np.asarray(p1, np.float64).reshape(-1, 3)
    nrm = np.asarray(normals, np.float64).reshape(-1, 3)
    d = b - a - (0.0 if drift is None else np.asarray(drift, np.float64).reshape(-1, 3))
    ln = np.linalg.norm(nrm, axis=1)
    ok = np.isfinite(d).all(axis=1) & np.isfinite(nrm).all(axis=1) & (ln > 0)
    if status is not None:
        for s in (status if isinstance(status, (tuple, list)) else (status,)):
            ok &= np.asarray(s) != 1
    if not ok.any():
        nan = float("nan")
        return dict(mean=nan, median=nan, p90=nan, n=0)
    n = nrm[ok] / ln[ok, None]
    dk = d[ok]
    t = dk - np.einsum("nd,nd->n", dk, n)[:, None] * n
    v = np.linalg.norm(t, axis=1) / float(dt)
    return dict(mean=float(v.mean()), median=float(np.median(v)), p90=float(np.percentile(v, 90)),
                n=int(ok.sum()))


def density_at(points, particles, h_p, strength=1.0, exclude=None, self_term=True):
    """sigma of Eq 45 at arbitrary points (float64, exact pair search): c
    sum_k W_spiky(|z - p_k|, h') over the particles, the particle indices in
    `exclude` (one per point, -1 for none) left out, plus the self term c W(0,
    h') of a particle standing at z (N-REF-2) when self_term."""
    z = np.asarray(points, np.float64).reshape(-1, 3)
    p = np.asarray(particles, np.float64).reshape(-1, 3)
    lists = cKDTree(p).query_ball_point(z, float(h_p))
    out = np.zeros(len(z))
    ex = np.full(len(z), -1) if exclude is None else np.asarray(exclude).reshape(-1)
    for i, js in enumerate(lists):
        js = np.asarray([j for j in js if j != ex[i]], np.int64)
        if js.size:
            r = np.linalg.norm(p[js] - z[i], axis=1)
            out[i] = float(ref.W_spiky(r, h_p).sum())
    w0 = float(ref.W_spiky(0.0, h_p)) if self_term else 0.0
    return float(strength) * (out + w0)


def dispersion_change(before, after, h_p, strength=1.0, moved_tol=1e-6):
    """Figure 37's measure of one dispersion event: for each particle i that
    the event moved from x (its place in `before`) to y (in `after`), the
    density difference Delta sigma(x, y) = sigma(x) - sigma(y) before the move
    and sigma(y) - sigma(x) after it, each sigma the density a particle at
    that place has (Eq 45 with its self term, i itself left out: at x before
    and at y after that is i's own density), the other particles as in
    `before` or `after`. 3.7.4: placing i exactly onto
    its comparison particle can leave a larger difference after the move
    than before; the influence boundary less. Returns dict(moved, before
    (mean Delta), after (mean |Delta after|), ratio (mean of |after| /
    before), worse (fraction with |after| > before))."""
    a = np.asarray(before, np.float64).reshape(-1, 3)
    b = np.asarray(after, np.float64).reshape(-1, 3)
    mv = np.nonzero(np.linalg.norm(b - a, axis=1) > moved_tol)[0]
    if mv.size == 0:
        nan = float("nan")
        return dict(moved=0, before=nan, after=nan, ratio=nan, worse=nan)
    x, y = a[mv], b[mv]
    # i itself is excluded everywhere: the self term stands for it
    d0 = density_at(x, a, h_p, strength, exclude=mv) - density_at(y, a, h_p, strength, exclude=mv)
    d1 = density_at(y, b, h_p, strength, exclude=mv) - density_at(x, b, h_p, strength, exclude=mv)
    keep = d0 > 0
    r = np.abs(d1[keep]) / d0[keep]
    return dict(moved=int(mv.size), before=float(d0.mean()), after=float(np.abs(d1).mean()),
                ratio=float(r.mean()) if r.size else float("nan"),
                worse=float(np.mean(np.abs(d1) > d0)))

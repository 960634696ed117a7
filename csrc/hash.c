/*
 * hash.c - the spatial hash of the fluid atoms (thesis 3.6.2, 3.6.3).
 *
 * HASH FUNCTION (Eq 52-53), float arithmetic only, the same operations in
 * the same order as glsl/hash.glsl (sp_cell, sp_hash):
 *     t = x + c;  q = t / s;  B = floor(q)                        per axis, Eq 52
 *     a = Bx*p1;  b = By*p2;  d = Bz*p3;  S = a + b;  S = S + d   Eq 53 sum
 *     m = S - h*floor(S/h)                                        Eq 53 mod
 *     if (m >= h) m -= h;  if (m < 0) m += h;                     rounding fix-ups
 *     m = clamp(m, 0, h - 1)                                      beyond the range
 * with p1, p2, p3 = 11113, 12979, 13513 (SP_HASH_P1..3). Every step is one
 * IEEE single operation in its own statement; nothing may be fused into a
 * multiply-add (gcc's -std=c11 implies -ffp-contract=off; clang honours the
 * pragma below; the build should also pass -ffp-contract=off).
 *
 * EXACT-RANGE CONTRACT. For a cell B (the float floor of Eq 52), H equals
 * the exact integer (Bx p1 + By p2 + Bz p3) mod h (the mathematical mod, in
 * [0, h)) whenever
 *     |Bx| p1 + |By| p2 + |Bz| p3 + h <= 2^24.
 * Then every product and partial sum is an integer below 2^24 (exact in
 * float), h*floor(S/h) is an integer of magnitude below 2^24 (exact), so m
 * is exact up to the one multiple of h by which a rounded S/h can move the
 * floor, and the fix-ups remove it. With h = 6067 that is |B| <= 445 cells
 * per axis along a diagonal, 1509 along x alone (at cell size 1.5: 667 and
 * 2263 units from the point -c). |S| < 2^24 alone does not suffice (partial
 * sums and h*floor(S/h) round beyond 2^24). Outside the range the result is still
 * an integer in [0, h - 1] (the clamp; NaN from an overflowing product gives
 * 0) but no longer the exact residue. tests/study/test_hash.py checks the range
 * against int64 arithmetic. Eq 52 itself is the float expression: a point
 * within a float rounding of a cell face may get the neighbouring cell; the
 * C side divides with IEEE rounding, GLSL 3.30 allows 2.5 ulp for `/` (and
 * flushing denormals), so CPU and GPU can differ there (the Eq 53 part is
 * immune: a floor off by one is caught by the fix-ups). tests/study/test_hash_gpu.py
 * holds glsl/hash.glsl to this file bit for bit inside the range off faces
 * and measures the rest (DEVIATIONS N-HASH-GPU; llvmpipe: `/` exact, no
 * fusing, only denormal x + c just below the face 0 parts).
 *
 * UINT32 OPTION (sp_hash_function, DEVIATIONS N-HASH-UINT): Eq 53 as
 * (uint32(Bx) p1 + uint32(By) p2 + uint32(Bz) p3) mod 2^32 mod h, each B
 * clamped to +-2^24 and converted through int32; the same in
 * glsl/hash.glsl under SP_HASH_FUNCTION 1. Not the thesis' arithmetic, an
 * option beside it for measurements; the float path stays the default.
 *
 * METHODS. A: each atom a is added to every cell of the box [a - r, a + r],
 * i.e. cells B(a - r) .. B(a + r) per axis. A_CULLED: only the cells of
 * that box whose closest point lies within r (1 + 1e-6) of a (N-HASH-2: the
 * tolerance covers the float rounding of Eq 52 so that culling never drops
 * an atom a query point can see). B: each atom once, in B(a); a query reads
 * the 8 cells containing the corners of [p - r, p + r] (needs s >= 2 r).
 *
 * GPU LAYOUT (Figure 18). Table texel b = (offset, count, 0, 0) of bucket b,
 * buckets in order; two pools with each bucket's elements contiguous:
 * positions (x, y, z, atom index), velocities (vx, vy, vz, key) where key =
 * Bx p1 + By p2 + Bz p3 of the grid cell the element was added for (the
 * float sum of Eq 53 before the mod, N-HASH-3: lets a shader skip atoms of
 * other cells that collide into the bucket; unused texels are 0). Textures are
 * texture_width wide, ceil(n / width) high (at least 1). Built by a counting
 * sort over the buckets: O(n_b + n_a), Theorem 2 (3.6.3).
 */
#include "internal.h"
#include "approx_internal.h"

#include <float.h>
#include <stdlib.h>
#include <string.h>

#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#endif

#define SP_HASH_DEFAULT_SIZE 6067
#define SP_HASH_DEFAULT_CELL 1.5f
#define SP_HASH_DEFAULT_RADIUS 3.0f
#define SP_HASH_DEFAULT_WIDTH 4096
#define SP_HASH_DEFAULT_MAX_TEX 16384
#define SP_HASH_CULL_TOL 1e-6
/* Culled insertion scans the unculled box: refuse beyond this many cells. */
#define SP_HASH_SCAN_LIMIT 268435456.0 /* 2^28 */

/* ---------------------------------------------------------------- Eq 52, 53 */

/* Eq 52 for one axis: floor((x + c) / s), in float. */
static inline float sp__cell1(float x, float cell, float offset)
{
    float t = x + offset;
    float q = t / cell;
    return floorf(q);
}

/* The cell key Bx p1 + By p2 + Bz p3 (Eq 53 before the mod), left to right;
 * glsl/hash.glsl sp_cell_key. */
static inline float sp__cell_key(float bx, float by, float bz)
{
    float a = bx * SP_HASH_P1;
    float b = by * SP_HASH_P2;
    float d = bz * SP_HASH_P3;
    float s = a + b;
    s = s + d;
    return s;
}

/* Eq 53: (Bx p1 + By p2 + Bz p3) mod h, in float, result in [0, h).
 * glsl/hash.glsl sp_hash_cell. */
static inline float sp__hash_cell(float bx, float by, float bz, float h)
{
    float s = sp__cell_key(bx, by, bz);
    float q = s / h;
    float fq = floorf(q);
    float hq = h * fq;
    float m = s - hq;
    if (m >= h) m = m - h;
    if (m < 0.0f) m = m + h;
    float top = h - 1.0f;
    m = fmaxf(m, 0.0f); /* fmaxf(NaN, 0) = 0 */
    m = fminf(m, top);
    return m;
}

/* SP_HASH_FUNCTION_UINT32 (the modern option beside Eq 53 in float,
 * DEVIATIONS N-HASH-UINT): a float cell coordinate as uint32 through int32
 * (two's complement). Clamped to +-2^24 first so that the conversion is
 * defined for every float (the build accepts only |B| < 2^24; a query far
 * outside reads the clamped cell's bucket); NaN gives 0. glsl/hash.glsl
 * sp_cell_u32. */
static inline uint32_t sp__cell_u32(float b)
{
    const float lim = (float)SP_FLOAT_EXACT_INT;
    if (isnan(b)) b = 0.0f;
    if (b < -lim) b = -lim;
    if (b > lim) b = lim;
    return (uint32_t)(int32_t)b;
}

/* Eq 53 in uint32 arithmetic, wrapping mod 2^32: (Bx p1 + By p2 + Bz p3)
 * mod 2^32 mod h. glsl/hash.glsl sp_hash_cell with SP_HASH_FUNCTION 1. */
static inline float sp__hash_cell_u32(float bx, float by, float bz, float h)
{
    uint32_t s = sp__cell_u32(bx) * 11113u + sp__cell_u32(by) * 12979u + sp__cell_u32(bz) * 13513u;
    return (float)(s % (uint32_t)h);
}

static inline float sp__hash_cell_fn(int fn, float bx, float by, float bz, float h)
{
    return fn == SP_HASH_FUNCTION_UINT32 ? sp__hash_cell_u32(bx, by, bz, h) : sp__hash_cell(bx, by, bz, h);
}

static inline float sp__hash_point(int fn, const float p[3], float cell, float offset, float h)
{
    float bx = sp__cell1(p[0], cell, offset);
    float by = sp__cell1(p[1], cell, offset);
    float bz = sp__cell1(p[2], cell, offset);
    return sp__hash_cell_fn(fn, bx, by, bz, h);
}

/* ---------------------------------------------------------------- objects */

/* One added element while building: the grid cell it was added for
 * (Eq 52's float floors) and its atom. */
typedef struct {
    float b[3];
    int atom;
} sp__elem;

struct sp_hash {
    sp_hash_desc d;
    int built;
    sp_hash_stats stats;
    float *table, *ppool, *vpool;   /* as uploaded */
    int *bucket_of;                 /* per added element (scratch) */
    sp__elem *elems;                /* per added element, insertion order (scratch) */
    sp__elem *sorted;               /* the same, pool (bucket) order (scratch) */
    float *sorted_cells;            /* 3 per element, pool order: the cell records' input (method B only) */
    float *axis[SP__MAX_THREADS];   /* per-axis scratch of the insertion, one per thread (see add_atom) */
    size_t axis_cap;
    int threads;                    /* of sp_hash_build (sp__cpu_threads of desc.threads) */
    int *pool_atom;                 /* atom index of each pool element */
    int *start;                     /* hash_size + 1 */
    sp__cells cells;                /* per-cell records (csrc/approx.c), off by default */
};

void sp_hash_desc_defaults(sp_hash_desc *d)
{
    if (!d) return;
    if (d->hash_size == 0) d->hash_size = SP_HASH_DEFAULT_SIZE;
    if (d->radius == 0.0f) d->radius = SP_HASH_DEFAULT_RADIUS;
    if (d->cell_size == 0.0f)
        d->cell_size = d->method == SP_HASH_B ? 2.0f * d->radius : SP_HASH_DEFAULT_CELL;
    if (d->max_texture_size == 0) d->max_texture_size = SP_HASH_DEFAULT_MAX_TEX;
    if (d->texture_width == 0)
        d->texture_width = d->max_texture_size > 0 && d->max_texture_size < SP_HASH_DEFAULT_WIDTH
                               ? d->max_texture_size
                               : SP_HASH_DEFAULT_WIDTH;
}

/* The arguments of sp_hash_indices, against the sp_hash_desc rows. */
static sp_result validate_cell(int hash_size, float s, float c)
{
    SP_TRY(sp__param_check_value("sp_hash_desc", "hash_size", hash_size));
    SP_TRY(sp__param_check_value("sp_hash_desc", "cell_size", s));
    return sp__param_check_value("sp_hash_desc", "offset", c);
}

static sp_result validate_function(int fn)
{
    if (fn != SP_HASH_FUNCTION_FLOAT && fn != SP_HASH_FUNCTION_UINT32)
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "hash_function = %d: must be 0 (FLOAT) or 1 (UINT32)", fn);
    return SP_OK;
}

static sp_result validate_desc(const sp_hash_desc *d)
{
    if (d->method != SP_HASH_A && d->method != SP_HASH_A_CULLED && d->method != SP_HASH_B)
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "method = %d: must be 0 (A), 1 (A_CULLED) or 2 (B)",
                        d->method);
    SP_TRY(validate_function(d->hash_function));
    SP_TRY(sp__params_check("sp_hash_desc", d));
    if (d->method == SP_HASH_B && d->cell_size < 2.0f * d->radius)
        return sp__fail(SP_ERR_OUT_OF_RANGE,
                        "cell_size = %g: method B needs cell_size >= 2 radius = %g (8 corner queries)",
                        d->cell_size, 2.0f * d->radius);
    if (d->texture_width > d->max_texture_size)
        return sp__fail(SP_ERR_LIMIT, "texture_width = %d: must be <= max_texture_size = %d",
                        d->texture_width, d->max_texture_size);
    int th = (int)(((int64_t)d->hash_size + d->texture_width - 1) / d->texture_width);
    if (th > d->max_texture_size)
        return sp__fail(SP_ERR_LIMIT,
                        "hash cell table of %d buckets needs %d x %d texels: height %d exceeds "
                        "max_texture_size = %d",
                        d->hash_size, d->texture_width, th, th, d->max_texture_size);
    return SP_OK;
}

sp_result sp_hash_create(const sp_hash_desc *desc, sp_hash **out)
{
    SP_CHECK_PTR(out);
    *out = NULL;
    SP_CHECK_PTR(desc);
    sp_hash_desc d = *desc;
    sp_hash_desc_defaults(&d);
    SP_TRY(validate_desc(&d));
    sp_hash *hs = calloc(1, sizeof *hs);
    if (!hs) return sp__fail(SP_ERR_OUT_OF_MEMORY, "sp_hash_create");
    hs->d = d;
    hs->threads = sp__cpu_threads(d.threads);
    hs->start = malloc(((size_t)d.hash_size + 1) * sizeof(int));
    int tw = d.texture_width, th = (d.hash_size + tw - 1) / tw;
    hs->table = calloc((size_t)tw * th * 4, sizeof(float));
    if (!hs->start || !hs->table) {
        sp_hash_destroy(hs);
        return sp__fail(SP_ERR_OUT_OF_MEMORY, "sp_hash_create: hash_size = %d", d.hash_size);
    }
    hs->stats.table_width = tw;
    hs->stats.table_height = th;
    *out = hs;
    return SP_OK;
}

void sp_hash_destroy(sp_hash *hs)
{
    if (!hs) return;
    free(hs->table);
    free(hs->ppool);
    free(hs->vpool);
    free(hs->bucket_of);
    free(hs->elems);
    free(hs->sorted);
    free(hs->sorted_cells);
    for (int t = 0; t < SP__MAX_THREADS; ++t) free(hs->axis[t]);
    free(hs->pool_atom);
    free(hs->start);
    sp__cells_free(&hs->cells);
    free(hs);
}

/* ---------------------------------------------------------------- build */

/* Per axis, the cell range [lo, hi] of the box [a - r, a + r] (method A)
 * or the single cell B(a) (method B). */
static void cell_range(const sp_hash_desc *d, const float *a, float lo[3], float hi[3])
{
    for (int k = 0; k < 3; ++k) {
        if (d->method == SP_HASH_B) {
            lo[k] = hi[k] = sp__cell1(a[k], d->cell_size, d->offset);
        } else {
            float am = a[k] - d->radius, ap = a[k] + d->radius;
            lo[k] = sp__cell1(am, d->cell_size, d->offset);
            hi[k] = sp__cell1(ap, d->cell_size, d->offset);
        }
    }
}

/* A_CULLED keeps a cell of the box when the cell box of (bx, by, bz),
 * [b s - c, (b + 1) s - c] per axis, reaches within r of a: the squared
 * closest-point distance, in double, summed x, y, z, at most rr^2 with rr =
 * r + 1e-6 (max |a_k| + |c| + r + s), a tolerance for the float rounding of
 * Eq 52 (N-HASH-2). */

/* The elements atom i adds: the cells of its box (culled for A_CULLED),
 * stored from element e on when `store`, else only counted. The work is
 * split per axis: the cell floors, their Eq 53 products B p (the same
 * float operations as sp__cell_key, in the same order: a + b, then + d) and
 * for A_CULLED the squared closest-point distance along that axis (in
 * double, as cell_touches_sphere adds them: x, then y, then z), so that a
 * cell of the box costs two float adds, the mod of Eq 53 and the culling
 * compare. Bit for bit the elements, buckets and keys of the cell-by-cell
 * form (the culling test above, sp__hash_cell_fn). `scratch` (one of
 * hs->axis) holds, per axis, axis_cap floors, products (floats) and
 * distances (doubles). */
static int64_t add_atom(sp_hash *hs, float *scratch, int i, const float *a, int64_t e, int store)
{
    const sp_hash_desc *d = &hs->d;
    float lo[3], hi[3];
    float h = (float)d->hash_size;
    const int culled = d->method == SP_HASH_A_CULLED, fn = d->hash_function;
    const float P[3] = {(float)SP_HASH_P1, (float)SP_HASH_P2, (float)SP_HASH_P3};
    cell_range(d, a, lo, hi);
    int n[3];
    size_t span = hs->axis_cap;
    float *bv = scratch, *pv = bv + 3 * span;       /* floors, products: 3 axes x span */
    double *ev = (double *)(pv + 3 * span);          /* squared distances: 3 axes x span */
    double rr2 = 0.0;
    if (culled) {
        double s = d->cell_size, c = d->offset, r = d->radius, amax = 0.0;
        for (int k = 0; k < 3; ++k)
            if (fabs((double)a[k]) > amax) amax = fabs((double)a[k]);
        double rr = r + SP_HASH_CULL_TOL * (amax + fabs(c) + r + s);
        rr2 = rr * rr;
    }
    for (int k = 0; k < 3; ++k) {
        n[k] = 0;
        for (float b = lo[k]; b <= hi[k]; b += 1.0f) {
            int j = n[k]++;
            bv[k * span + j] = b;
            pv[k * span + j] = b * P[k];
            if (culled) {
                double s = d->cell_size, c = d->offset, x = a[k], blo = b * s - c, bhi = (b + 1.0) * s - c, q = 0.0;
                if (x < blo) q = blo - x;
                else if (x > bhi) q = x - bhi;
                ev[k * span + j] = q * q;
            }
        }
    }
    int64_t added = 0;
    for (int z = 0; z < n[2]; ++z)
        for (int y = 0; y < n[1]; ++y) {
            for (int x = 0; x < n[0]; ++x) {
                if (culled) {
                    /* ((0 + ex) + ey) + ez */
                    double d2 = ev[x];
                    d2 += ev[span + y];
                    d2 += ev[2 * span + z];
                    if (!(d2 <= rr2)) continue;
                }
                if (store) {
                    int64_t k = e + added;
                    float bx = bv[x], by = bv[span + y], bz = bv[2 * span + z];
                    float m;
                    if (fn == SP_HASH_FUNCTION_FLOAT) {
                        /* sp__hash_cell on the precomputed products */
                        float sum = pv[x] + pv[span + y];
                        sum = sum + pv[2 * span + z];
                        float q = sum / h;
                        float fq = floorf(q);
                        float hq = h * fq;
                        m = sum - hq;
                        if (m >= h) m = m - h;
                        if (m < 0.0f) m = m + h;
                        m = fmaxf(m, 0.0f);
                        m = fminf(m, h - 1.0f);
                    } else {
                        m = sp__hash_cell_fn(fn, bx, by, bz, h);
                    }
                    hs->bucket_of[k] = (int)m;
                    sp__elem *el = hs->elems + k;
                    el->b[0] = bx;
                    el->b[1] = by;
                    el->b[2] = bz;
                    el->atom = i;
                }
                ++added;
            }
        }
    return added;
}

static int cmp_cell(const void *pa, const void *pb)
{
    const float *a = pa, *b = pb;
    for (int k = 2; k >= 0; --k) {
        if (a[k] < b[k]) return -1;
        if (a[k] > b[k]) return 1;
    }
    return 0;
}

static int same_cell(const float *a, const float *b)
{
    return a[0] == b[0] && a[1] == b[1] && a[2] == b[2];
}

/* The distinct grid cells among a bucket's elements (equal cells always
 * share a bucket, so the sum over the buckets is the unique grid cells of
 * Tables 1-4). Most buckets hold one or two cells: a list of the distinct
 * ones so far; past DISTINCT_LIST of them, a sort of the bucket's cells in
 * `scratch` (3 floats per element). */
#define DISTINCT_LIST 16
static int64_t distinct_cells(const sp__elem *el, int cnt, float *scratch)
{
    const float *seen[DISTINCT_LIST];
    int ns = 0;
    for (int k = 0; k < cnt; ++k) {
        const float *b = el[k].b;
        int j = ns - 1;
        while (j >= 0 && !same_cell(seen[j], b)) --j;   /* newest first: runs of one cell */
        if (j >= 0) continue;
        if (ns == DISTINCT_LIST) {
            for (int m = 0; m < cnt; ++m) memcpy(scratch + 3 * (size_t)m, el[m].b, 3 * sizeof(float));
            qsort(scratch, (size_t)cnt, 3 * sizeof(float), cmp_cell);
            int64_t u = 1;
            for (int m = 1; m < cnt; ++m) u += cmp_cell(scratch + 3 * (size_t)(m - 1), scratch + 3 * (size_t)m) != 0;
            return u;
        }
        seen[ns++] = b;
    }
    return ns;
}

static sp_result grow(void **p, size_t need, size_t elem, const char *what)
{
    void *q = realloc(*p, need > 0 ? need * elem : elem);
    if (!q) return sp__fail(SP_ERR_OUT_OF_MEMORY, "sp_hash_build: %s of %zu elements", what, need);
    *p = q;
    return SP_OK;
}

/* The pool of `total` elements fits its texture and float offsets. */
static sp_result check_elements(const sp_hash_desc *d, double total)
{
    int W = d->texture_width;
    double pool_h = ceil(total / W);
    if (pool_h < 1) pool_h = 1;
    if (pool_h > d->max_texture_size)
        return sp__fail(SP_ERR_LIMIT,
                        "attribute pool of %.0f added elements needs %d x %.0f texels: height %.0f exceeds "
                        "max_texture_size = %d",
                        total, W, pool_h, pool_h, d->max_texture_size);
    if (total >= SP_FLOAT_EXACT_INT)
        return sp__fail(SP_ERR_LIMIT, "added elements = %.0f: must be < %d (pool offsets are floats)", total,
                        SP_FLOAT_EXACT_INT);
    return SP_OK;
}

/* A_CULLED stores straight into buffers sized for the unculled box when it
 * holds at most this many cells; beyond it, a counting pass first. */
#define SP_HASH_ONE_PASS_LIMIT 4194304.0 /* 2^22 */

/* The shares of sp_hash_build's parallel phases (csrc/parallel.c). Share t
 * makes the elements of atoms [atom_lo[t], atom_lo[t + 1]) from element
 * elem_lo[t] on; sorts, and writes the table texels and statistics of,
 * buckets [bucket_lo[t], bucket_lo[t + 1]); and writes the pool texels of
 * the t-th of T equal element ranges. Each writes only its own part, so
 * the hash is the same bit for bit at any number of threads. */
typedef struct {
    sp_hash *hs;
    const float *positions, *velocities;
    int atom_lo[SP__MAX_THREADS + 1];
    int64_t elem_lo[SP__MAX_THREADS];
    int64_t made[SP__MAX_THREADS];
    int bucket_lo[SP__MAX_THREADS + 1];
    size_t n_e;
    int want_cells;
    int64_t nonempty[SP__MAX_THREADS], unique[SP__MAX_THREADS], largest[SP__MAX_THREADS];
} sp__build;

/* Below this many atoms a build runs on the calling thread alone. */
#define SP_HASH_THREAD_MIN_ATOMS 2048

static void build_elements(void *arg, int t, int T)
{
    sp__build *b = arg;
    (void)T;
    int64_t e = b->elem_lo[t];
    for (int i = b->atom_lo[t]; i < b->atom_lo[t + 1]; ++i)
        e += add_atom(b->hs, b->hs->axis[t], i, b->positions + 3 * (size_t)i, e, 1);
    b->made[t] = e - b->elem_lo[t];
}

/* The counting sort's scatter for the share's buckets, in element order
 * (stable); start[k] of those buckets ends at start[k + 1]. */
static void build_scatter(void *arg, int t, int T)
{
    sp__build *b = arg;
    sp_hash *hs = b->hs;
    (void)T;
    const int lo = b->bucket_lo[t], hi = b->bucket_lo[t + 1];
    int *start = hs->start;
    for (size_t k = 0; k < b->n_e; ++k) {
        int bk = hs->bucket_of[k];
        if (bk >= lo && bk < hi) hs->sorted[start[bk]++] = hs->elems[k];
    }
}

static void build_pools(void *arg, int t, int T)
{
    sp__build *b = arg;
    sp_hash *hs = b->hs;
    size_t s0 = b->n_e * (size_t)t / (size_t)T, s1 = b->n_e * (size_t)(t + 1) / (size_t)T;
    for (size_t s = s0; s < s1; ++s) {
        const sp__elem *el = hs->sorted + s;
        int i = el->atom;
        const float *a = b->positions + 3 * (size_t)i;
        float *pp = hs->ppool + 4 * s, *vp = hs->vpool + 4 * s;
        pp[0] = a[0];
        pp[1] = a[1];
        pp[2] = a[2];
        pp[3] = (float)i;
        if (b->velocities) {
            const float *v = b->velocities + 3 * (size_t)i;
            vp[0] = v[0];
            vp[1] = v[1];
            vp[2] = v[2];
        } else {
            vp[0] = vp[1] = vp[2] = 0.0f;
        }
        vp[3] = sp__cell_key(el->b[0], el->b[1], el->b[2]); /* N-HASH-3: the cell it was added for */
        hs->pool_atom[s] = i;
        if (b->want_cells) memcpy(hs->sorted_cells + 3 * s, el->b, 3 * sizeof(float));
    }
}

/* The table texels (offset, count, 0, 0) of the share's buckets and their
 * part of Tables 1-4's statistics; distinct_cells' qsort scratch is the
 * element list (free by now: 16 bytes per element, 12 needed), each bucket
 * at its own offset. */
static void build_table(void *arg, int t, int T)
{
    sp__build *b = arg;
    sp_hash *hs = b->hs;
    (void)T;
    const int *start = hs->start;
    float *scratch = (float *)hs->elems;
    int64_t nonempty = 0, unique = 0, largest = 0;
    for (int k = b->bucket_lo[t]; k < b->bucket_lo[t + 1]; ++k) {
        int off = start[k], cnt = start[k + 1] - start[k];
        float *tx = hs->table + 4 * (size_t)k;
        tx[0] = (float)off;
        tx[1] = (float)cnt;
        tx[2] = tx[3] = 0.0f;
        if (cnt == 0) continue;
        ++nonempty;
        if (cnt > largest) largest = cnt;
        unique += distinct_cells(hs->sorted + off, cnt, scratch + 3 * (size_t)off);
    }
    b->nonempty[t] = nonempty;
    b->unique[t] = unique;
    b->largest[t] = largest;
}

sp_result sp_hash_build(sp_hash *hs, const float *positions, const float *velocities, int count)
{
    SP_CHECK_PTR(hs);
    if (count < 0 || count >= SP_FLOAT_EXACT_INT)
        return sp__fail(SP_ERR_OUT_OF_RANGE, "count = %d: must be in [0, %d) (atom indices are floats)",
                        count, SP_FLOAT_EXACT_INT);
    if (count > 0) SP_CHECK_PTR(positions);
    double t0 = sp__now_ms();
    const sp_hash_desc *d = &hs->d;
    hs->built = 0;

    /* the shares of the parallel phases: atoms in equal ranges */
    sp__build B = {.hs = hs, .positions = positions, .velocities = velocities};
    int T = count < SP_HASH_THREAD_MIN_ATOMS ? 1 : hs->threads;
    for (int t = 0; t <= T; ++t) B.atom_lo[t] = (int)((int64_t)count * t / T);
    double chunk[SP__MAX_THREADS] = {0};    /* cells scanned (later: elements) per atom share */

    /* validate and count the elements (pass 1) */
    double total = 0.0, scanned = 0.0;
    double span = 1.0;
    for (int i = 0, t = 0; i < count; ++i) {
        while (i >= B.atom_lo[t + 1]) ++t;
        const float *a = positions + 3 * (size_t)i;
        if (!sp__all_finite(a, 3))
            return sp__fail(SP_ERR_INVALID_ARGUMENT, "positions[%d] = (%g, %g, %g): must be finite", i, a[0],
                            a[1], a[2]);
        if (velocities && !sp__all_finite(velocities + 3 * (size_t)i, 3))
            return sp__fail(SP_ERR_INVALID_ARGUMENT, "velocities[%d]: must be finite", i);
        float lo[3], hi[3];
        cell_range(d, a, lo, hi);
        double cells = 1.0;
        for (int k = 0; k < 3; ++k) {
            if (!(fabsf(lo[k]) < (float)SP_FLOAT_EXACT_INT && fabsf(hi[k]) < (float)SP_FLOAT_EXACT_INT))
                return sp__fail(SP_ERR_OUT_OF_RANGE,
                                "positions[%d][%d] = %g: its cells must lie within +-2^24 of the origin "
                                "(|(x +- radius + offset) / cell_size| < %d)",
                                i, k, a[k], SP_FLOAT_EXACT_INT);
            double w = (double)(hi[k] - lo[k] + 1.0f);
            cells *= w;
            if (w > span) span = w;
        }
        scanned += cells;
        chunk[t] += cells;
    }
    if (d->method == SP_HASH_A_CULLED && scanned > SP_HASH_SCAN_LIMIT)
        return sp__fail(SP_ERR_LIMIT, "culled insertion would scan %.0f cells: must be <= %.0f "
                        "(raise cell_size)", scanned, SP_HASH_SCAN_LIMIT);
    /* the per-axis scratch of add_atom, one per thread: floors and products (floats), squared distances (doubles) */
    if (span > hs->axis_cap) {
        size_t cap = (size_t)span;
        for (int t = 0; t < hs->threads; ++t)
            SP_TRY(grow((void **)&hs->axis[t], 3 * cap * (2 * sizeof(float) + sizeof(double)), 1, "axis scratch"));
        hs->axis_cap = cap;
    }
    int one_pass = d->method != SP_HASH_A_CULLED || scanned <= SP_HASH_ONE_PASS_LIMIT;
    if (!one_pass) {
        for (int t = 0; t < T; ++t) {
            chunk[t] = 0.0;
            for (int i = B.atom_lo[t]; i < B.atom_lo[t + 1]; ++i)
                chunk[t] += (double)add_atom(hs, hs->axis[0], i, positions + 3 * (size_t)i, 0, 0);
            total += chunk[t];
        }
    } else {
        total = scanned;            /* A, B: exact; A_CULLED: an upper bound until the elements are made */
    }
    /* an exact count (A, B, or A_CULLED counted first) is checked before anything is allocated */
    if (d->method != SP_HASH_A_CULLED || !one_pass) SP_TRY(check_elements(d, total));
    size_t cap = (size_t)total;

    /* the elements (pass 2): each atom share from the sum of the shares'
     * counts (or bounds) before it, then moved together in atom order */
    SP_TRY(grow((void **)&hs->bucket_of, cap, sizeof(int), "bucket list"));
    SP_TRY(grow((void **)&hs->elems, cap, sizeof(sp__elem), "element list"));
    for (int t = 0; t < T; ++t) B.elem_lo[t] = t == 0 ? 0 : B.elem_lo[t - 1] + (int64_t)chunk[t - 1];
    sp__parallel(T, build_elements, &B);
    int64_t e = B.made[0];
    for (int t = 1; t < T; ++t) {
        if (B.elem_lo[t] != e) {
            memmove(hs->bucket_of + e, hs->bucket_of + B.elem_lo[t], (size_t)B.made[t] * sizeof(int));
            memmove(hs->elems + e, hs->elems + B.elem_lo[t], (size_t)B.made[t] * sizeof(sp__elem));
        }
        e += B.made[t];
    }
    total = (double)e;

    SP_TRY(check_elements(d, total));
    int W = d->texture_width;
    double pool_h = ceil(total / W);
    if (pool_h < 1) pool_h = 1;
    size_t n_e = (size_t)total, pool_texels = (size_t)W * (size_t)pool_h;
    int want_cells = hs->cells.d.enabled;
    SP_TRY(grow((void **)&hs->sorted, n_e, sizeof(sp__elem), "sorted element list"));
    SP_TRY(grow((void **)&hs->pool_atom, n_e, sizeof(int), "pool index"));
    SP_TRY(grow((void **)&hs->ppool, 4 * pool_texels, sizeof(float), "position pool"));
    SP_TRY(grow((void **)&hs->vpool, 4 * pool_texels, sizeof(float), "velocity pool"));
    if (want_cells) SP_TRY(grow((void **)&hs->sorted_cells, 3 * n_e, sizeof(float), "cell list"));
    B.n_e = n_e;
    B.want_cells = want_cells;

    /* counting sort by bucket (3.6.3), stable: the table offsets, the
     * elements scattered into bucket order (16 bytes each; each share the
     * buckets of about n_e / T elements), then the pools written in order
     * from them (the atoms' own arrays are the only scattered reads) */
    int nb = d->hash_size;
    int *start = hs->start;
    memset(start, 0, ((size_t)nb + 1) * sizeof(int));
    for (size_t k = 0; k < n_e; ++k) start[hs->bucket_of[k] + 1]++;
    for (int b = 0; b < nb; ++b) start[b + 1] += start[b];
    B.bucket_lo[0] = 0;
    for (int t = 1; t < T; ++t) {   /* the first bucket whose offset reaches t n_e / T */
        int64_t want = (int64_t)n_e * t / T;
        int lo = B.bucket_lo[t - 1], hi = nb;
        while (lo < hi) {
            int mid = lo + (hi - lo) / 2;
            if (start[mid] < want) lo = mid + 1;
            else hi = mid;
        }
        B.bucket_lo[t] = lo;
    }
    B.bucket_lo[T] = nb;
    sp__parallel(T, build_scatter, &B);
    memmove(start + 1, start, (size_t)nb * sizeof(int));
    start[0] = 0;
    sp__parallel(T, build_pools, &B);
    /* unused texels are 0 */
    memset(hs->ppool + 4 * n_e, 0, 4 * (pool_texels - n_e) * sizeof(float));
    memset(hs->vpool + 4 * n_e, 0, 4 * (pool_texels - n_e) * sizeof(float));

    /* the per-cell records, from the pools just sorted */
    hs->cells.built = 0;
    if (want_cells)
        SP_TRY(sp__cells_build(&hs->cells, d, hs->stats.table_width, hs->stats.table_height, start, hs->ppool,
                               hs->vpool, hs->sorted_cells));

    /* the table, and the statistics of Tables 1-4 */
    int tw = hs->stats.table_width, th = hs->stats.table_height;
    memset(hs->table + 4 * (size_t)nb, 0, ((size_t)tw * th - (size_t)nb) * 4 * sizeof(float));
    sp__parallel(T, build_table, &B);
    int64_t nonempty = 0, unique = 0, largest = 0;
    for (int t = 0; t < T; ++t) {
        nonempty += B.nonempty[t];
        unique += B.unique[t];
        if (B.largest[t] > largest) largest = B.largest[t];
    }
    sp_hash_stats *st = &hs->stats;
    st->added_elements = (int64_t)n_e;
    st->unique_grid_cells = unique;
    st->nonempty_buckets = nonempty;
    st->collision_pct = unique > 0 ? 100.0 * (1.0 - (double)nonempty / (double)unique) : 0.0;
    st->avg_elts_nonempty_grid = unique > 0 ? (double)n_e / (double)unique : 0.0;
    st->avg_elts_nonempty_hash = nonempty > 0 ? (double)n_e / (double)nonempty : 0.0;
    st->pool_width = W;
    st->pool_height = (int)pool_h;
    st->bytes = ((int64_t)tw * th + 2 * (int64_t)W * (int64_t)pool_h) * 4 * (int64_t)sizeof(float);
    st->atom_count = count;
    st->max_bucket_elements = largest;
    hs->built = 1;
    st->build_ms = sp__now_ms() - t0;
    return SP_OK;
}

sp_result sp_hash_get_stats(sp_hash *hs, sp_hash_stats *out)
{
    SP_CHECK_PTR(hs);
    SP_CHECK_PTR(out);
    if (!hs->built) return sp__fail(SP_ERR_STATE, "sp_hash_get_stats: call sp_hash_build first");
    *out = hs->stats;
    return SP_OK;
}

sp_result sp_hash_get_textures(sp_hash *hs, float *table, float *position_pool, float *velocity_pool)
{
    SP_CHECK_PTR(hs);
    if (!hs->built) return sp__fail(SP_ERR_STATE, "sp_hash_get_textures: call sp_hash_build first");
    const sp_hash_stats *st = &hs->stats;
    size_t tn = (size_t)st->table_width * st->table_height * 4;
    size_t pn = (size_t)st->pool_width * st->pool_height * 4;
    if (table) memcpy(table, hs->table, tn * sizeof(float));
    if (position_pool) memcpy(position_pool, hs->ppool, pn * sizeof(float));
    if (velocity_pool) memcpy(velocity_pool, hs->vpool, pn * sizeof(float));
    return SP_OK;
}

sp_result sp_hash_query(sp_hash *hs, const float point[3], int32_t *indices, int capacity, int *found)
{
    SP_CHECK_PTR(hs);
    SP_CHECK_PTR(point);
    SP_CHECK_PTR(found);
    *found = 0;
    if (capacity < 0) return sp__fail(SP_ERR_OUT_OF_RANGE, "capacity = %d: must be >= 0", capacity);
    if (capacity > 0) SP_CHECK_PTR(indices);
    if (!sp__all_finite(point, 3))
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "point = (%g, %g, %g): must be finite", point[0], point[1],
                        point[2]);
    if (!hs->built) return sp__fail(SP_ERR_STATE, "sp_hash_query: call sp_hash_build first");
    const sp_hash_desc *d = &hs->d;
    float h = (float)d->hash_size;
    int buckets[8], nq = 0;
    if (d->method == SP_HASH_B) {
        /* the 8 cells holding the corners of [p - r, p + r] */
        for (int cz = 0; cz < 2; ++cz)
            for (int cy = 0; cy < 2; ++cy)
                for (int cx = 0; cx < 2; ++cx) {
                    float q[3] = {cx ? point[0] + d->radius : point[0] - d->radius,
                                  cy ? point[1] + d->radius : point[1] - d->radius,
                                  cz ? point[2] + d->radius : point[2] - d->radius};
                    buckets[nq++] = (int)sp__hash_point(d->hash_function, q, d->cell_size, d->offset, h);
                }
    } else {
        buckets[nq++] = (int)sp__hash_point(d->hash_function, point, d->cell_size, d->offset, h);
    }
    int n = 0;
    for (int q = 0; q < nq; ++q)
        for (int s = hs->start[buckets[q]]; s < hs->start[buckets[q] + 1]; ++s) {
            if (n < capacity) indices[n] = hs->pool_atom[s];
            ++n;
        }
    *found = n;
    return SP_OK;
}

static sp_result hash_points(int fn, const float *points, int count, float cell_size, float offset, int hash_size,
                             float *out)
{
    if (count < 0 || count >= SP_FLOAT_EXACT_INT)
        return sp__fail(SP_ERR_OUT_OF_RANGE, "count = %d: must be in [0, %d)", count, SP_FLOAT_EXACT_INT);
    SP_TRY(validate_cell(hash_size, cell_size, offset));
    if (count == 0) return SP_OK;
    SP_CHECK_PTR(points);
    SP_CHECK_PTR(out);
    for (int i = 0; i < count; ++i)
        if (!sp__all_finite(points + 3 * (size_t)i, 3))
            return sp__fail(SP_ERR_INVALID_ARGUMENT, "points[%d] = (%g, %g, %g): must be finite", i,
                            points[3 * i], points[3 * i + 1], points[3 * i + 2]);
    float h = (float)hash_size;
    for (int i = 0; i < count; ++i) out[i] = sp__hash_point(fn, points + 3 * (size_t)i, cell_size, offset, h);
    return SP_OK;
}

sp_result sp_hash_indices(const float *points, int count, float cell_size, float offset, int hash_size,
                          float *out)
{
    return hash_points(SP_HASH_FUNCTION_FLOAT, points, count, cell_size, offset, hash_size, out);
}

sp_result sp_hash_buckets(const sp_hash_desc *desc, const float *points, int count, float *out)
{
    SP_CHECK_PTR(desc);
    sp_hash_desc d = *desc;
    sp_hash_desc_defaults(&d);
    SP_TRY(validate_function(d.hash_function));
    return hash_points(d.hash_function, points, count, d.cell_size, d.offset, d.hash_size, out);
}

/* The resolved desc of a hash (for the surface module: the shader needs the
 * cell size, offset, hash size and radius the table was built with).
 * Declared in internal.h. */
sp_result sp__hash_desc(sp_hash *hs, sp_hash_desc *out)
{
    SP_CHECK_PTR(hs);
    SP_CHECK_PTR(out);
    *out = hs->d;
    return SP_OK;
}

sp_result sp__hash_arrays(sp_hash *hs, const float **table, const float **position_pool,
                          const float **velocity_pool)
{
    SP_CHECK_PTR(hs);
    if (!hs->built) return sp__fail(SP_ERR_STATE, "sp_hash_get_textures: call sp_hash_build first");
    *table = hs->table;
    *position_pool = hs->ppool;
    *velocity_pool = hs->vpool;
    return SP_OK;
}

/* ---------------------------------------------------------------- per-cell records */

sp_result sp_hash_set_cells(sp_hash *hs, const sp_hash_cells_desc *desc)
{
    SP_CHECK_PTR(hs);
    sp_hash_cells_desc d = {0};
    if (desc) d = *desc;
    if (d.enabled != 0 && d.enabled != 1)
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "cells.enabled = %d: must be 0 or 1", d.enabled);
    if (d.merge_buckets != 0 && d.merge_buckets != 1)
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "cells.merge_buckets = %d: must be 0 or 1", d.merge_buckets);
    if (!isfinite(d.sphere_radius) || d.sphere_radius < 0.0f)
        return sp__fail(SP_ERR_OUT_OF_RANGE, "cells.sphere_radius = %g: must be finite and >= 0 (0: cell_size / 2)",
                        (double)d.sphere_radius);
    if (d.enabled && hs->d.method != SP_HASH_B)
        return sp__fail(SP_ERR_INVALID_ARGUMENT,
                        "cells.enabled = 1 needs hash method 2 (B): each atom in one grid cell (3.8.1); method = %d",
                        hs->d.method);
    hs->cells.d = d;
    hs->cells.built = 0;
    return SP_OK;
}

sp_result sp_hash_get_cells_stats(sp_hash *hs, sp_hash_cells_stats *out)
{
    SP_CHECK_PTR(hs);
    SP_CHECK_PTR(out);
    if (!hs->built || !hs->cells.built)
        return sp__fail(SP_ERR_STATE, "sp_hash_get_cells_stats: no records (sp_hash_set_cells with enabled = 1, "
                                      "then sp_hash_build)");
    *out = hs->cells.stats;
    return SP_OK;
}

sp_result sp_hash_get_cell_textures(sp_hash *hs, float *cell_table, float *records)
{
    SP_CHECK_PTR(hs);
    if (!hs->built || !hs->cells.built)
        return sp__fail(SP_ERR_STATE, "sp_hash_get_cell_textures: no records (sp_hash_set_cells with enabled = 1, "
                                      "then sp_hash_build)");
    const sp_hash_cells_stats *st = &hs->cells.stats;
    if (cell_table)
        memcpy(cell_table, hs->cells.table, (size_t)st->table_width * st->table_height * 4 * sizeof(float));
    if (records)
        memcpy(records, hs->cells.records, (size_t)st->record_width * st->record_height * 4 * sizeof(float));
    return SP_OK;
}

const sp__cells *sp__hash_cells(sp_hash *hs)
{
    return hs && hs->built && hs->cells.built ? &hs->cells : NULL;
}

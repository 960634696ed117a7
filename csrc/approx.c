/* approx.c - the per-cell records of the approximations of thesis 3.8,
 * built on the CPU in the same sp_hash_build as the hash.
 *
 * One record per grid cell of a method-B hash (each atom is in one cell),
 * or with merge_buckets one per bucket (colliding grid cells merged, the
 * structure 3.8.3 warns about). For the cell's atoms a_1..a_n (float
 * positions, velocities v_j):
 *   key      Bx p1 + By p2 + Bz p3 (the velocity pool's w, N-HASH-3): the
 *            shader finds a queried cell's record among its bucket's by it
 *   centre   (B + 0.5) s - c in float: the centre of the "grid cell sphere"
 *            of the AMA (3.8.4); its radius R is the sphere_radius
 *   n, v     atom count and average velocity (Eq 55's N_ga; 3.8.4's velocity)
 *   o, rho   expansion centre: the centre of the atoms' bounding box, in
 *            float; rho = max |a_j - o| (double, rounded up to float), so
 *            Figure 40's condition "every atom closer to o than x" is
 *            |x - o| > rho (DEVIATIONS N-MP-1)
 *   M        Eq 74 with c = 1 about o, s <= 2, in real form: with
 *            R_s^t(y) = |y|^s Y_s^t(y) = C_s^t(y) + i S_s^t(y), Y normalised
 *            as sqrt((s-|t|)!/(s+|t|)!) P_s^|t|(cos theta) e^(i t phi) (the
 *            normalisation for which Eq 69 holds, N-MP-2),
 *              M_s^t = sum_j conj(R_s^t(a_j - o)),
 *            stored as M00, M10, Re M11, Im M11, M20, Re M21, Im M21, Re M22,
 *            Im M22 (M_s^-t = conj M_s^t and Im M_s^0 = 0: 9 reals, Eq 75):
 *              C00 = 1, C10 = z, C11 = x/sqrt2, S11 = y/sqrt2,
 *              C20 = z^2 - (x^2 + y^2)/2, C21 = sqrt(3/2) z x,
 *              S21 = sqrt(3/2) z y, C22 = sqrt(3/8)(x^2 - y^2),
 *              S22 = sqrt(3/8) 2 x y.
 * Sums in double. Records are in bucket order, a bucket's cells sorted by
 * (z, y, x); the cell table gives each bucket's first record and count.
 * O(n log n) in the atoms of the largest bucket, O(n_b + n_a) otherwise. */
#include "approx_internal.h"

#include <float.h>
#include <stdlib.h>
#include <string.h>

#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#endif

typedef struct sp__entry {
    float b[3];
    int s;            /* pool entry */
} sp__entry;

static int sp__cmp_entry(const void *pa, const void *pb)
{
    const sp__entry *a = pa, *b = pb;
    for (int k = 2; k >= 0; --k) {
        if (a->b[k] < b->b[k]) return -1;
        if (a->b[k] > b->b[k]) return 1;
    }
    return (a->s > b->s) - (a->s < b->s);
}

static int sp__same_cell(const sp__entry *a, const sp__entry *b)
{
    return a->b[0] == b->b[0] && a->b[1] == b->b[1] && a->b[2] == b->b[2];
}

#define SP__SQ2 1.4142135623730951
#define SP__SQ32 1.2247448713915890
#define SP__SQ38 0.6123724356957945

/* The 9 real values of Eq 74 for one atom at y = a - o. */
static void sp__moment_terms(const double y[3], double m[9])
{
    double x = y[0], yy = y[1], z = y[2];
    m[0] = 1.0;
    m[1] = z;
    m[2] = x / SP__SQ2;
    m[3] = -yy / SP__SQ2;                      /* Im M = -sum S */
    m[4] = z * z - 0.5 * (x * x + yy * yy);
    m[5] = SP__SQ32 * z * x;
    m[6] = -SP__SQ32 * z * yy;
    m[7] = SP__SQ38 * (x * x - yy * yy);
    m[8] = -SP__SQ38 * 2.0 * x * yy;
}

/* One record from the pool entries e[0..n) (their atoms). */
static void sp__record(const sp_hash_desc *d, float sphere, const sp__entry *e, int n, int cells,
                       const float *ppool, const float *vpool, float *rec)
{
    double mn[3] = {DBL_MAX, DBL_MAX, DBL_MAX}, mx[3] = {-DBL_MAX, -DBL_MAX, -DBL_MAX};
    double v[3] = {0, 0, 0};
    for (int i = 0; i < n; ++i) {
        const float *a = ppool + 4 * (size_t)e[i].s, *w = vpool + 4 * (size_t)e[i].s;
        for (int k = 0; k < 3; ++k) {
            if (a[k] < mn[k]) mn[k] = a[k];
            if (a[k] > mx[k]) mx[k] = a[k];
            v[k] += w[k];
        }
    }
    float o[3];
    for (int k = 0; k < 3; ++k) o[k] = (float)((mn[k] + mx[k]) * 0.5);
    double rho2 = 0.0, m[9] = {0}, t[9];
    for (int i = 0; i < n; ++i) {
        const float *a = ppool + 4 * (size_t)e[i].s;
        double y[3] = {(double)a[0] - o[0], (double)a[1] - o[1], (double)a[2] - o[2]};
        double r2 = y[0] * y[0] + y[1] * y[1] + y[2] * y[2];
        if (r2 > rho2) rho2 = r2;
        sp__moment_terms(y, t);
        for (int k = 0; k < 9; ++k) m[k] += t[k];
    }
    double rho = sqrt(rho2);
    float rhof = (float)rho;
    if ((double)rhof < rho) rhof = nextafterf(rhof, FLT_MAX); /* never below the true rho */
    const float *b = e[0].b;
    float s = d->cell_size, c = d->offset;
    float key = vpool[4 * (size_t)e[0].s + 3];
    for (int k = 0; k < 3; ++k) {
        float q = b[k] + 0.5f;
        q = q * s;
        rec[k] = q - c;                               /* texel 0: grid cell centre */
    }
    rec[3] = key;
    for (int k = 0; k < 3; ++k) rec[4 + k] = (float)(v[k] / n);   /* texel 1 */
    rec[7] = (float)n;
    rec[8] = o[0];                                    /* texel 2 */
    rec[9] = o[1];
    rec[10] = o[2];
    rec[11] = rhof;
    for (int k = 0; k < 9; ++k) rec[12 + k] = (float)m[k];    /* texels 3, 4, 5.x */
    rec[21] = sphere;
    rec[22] = (float)cells;
    rec[23] = 0.0f;
}

sp_result sp__cells_build(sp__cells *c, const sp_hash_desc *d, int table_width, int table_height,
                          const int *start, const float *ppool, const float *vpool, const float *cells)
{
    double t0 = sp__now_ms();
    c->built = 0;
    int nb = d->hash_size;
    size_t n_e = (size_t)start[nb];
    float sphere = c->d.sphere_radius > 0.0f ? c->d.sphere_radius : 0.5f * d->cell_size;
    size_t tn = (size_t)table_width * table_height * 4;
    if (!c->table) {
        c->table = calloc(tn, sizeof(float));
        if (!c->table) return sp__fail(SP_ERR_OUT_OF_MEMORY, "sp_hash_build: cell table of %zu floats", tn);
    }
    memset(c->table, 0, tn * sizeof(float));
    if (c->scratch_cap < (n_e ? n_e : 1) * sizeof(sp__entry)) {
        void *p = realloc(c->scratch, (n_e ? n_e : 1) * sizeof(sp__entry));
        if (!p) return sp__fail(SP_ERR_OUT_OF_MEMORY, "sp_hash_build: cell records scratch of %zu entries", n_e);
        c->scratch = p;
        c->scratch_cap = (n_e ? n_e : 1) * sizeof(sp__entry);
    }
    sp__entry *e = c->scratch;
    for (size_t s = 0; s < n_e; ++s) {
        memcpy(e[s].b, cells + 3 * s, 3 * sizeof(float));
        e[s].s = (int)s;
    }
    /* count the records: sort each bucket's entries by cell */
    int64_t nrec = 0, colliding = 0, maxrec = 0;
    for (int b = 0; b < nb; ++b) {
        int off = start[b], cnt = start[b + 1] - start[b];
        if (cnt == 0) continue;
        qsort(e + off, (size_t)cnt, sizeof *e, sp__cmp_entry);
        int distinct = 1;
        for (int k = 1; k < cnt; ++k) distinct += !sp__same_cell(e + off + k - 1, e + off + k);
        int here = c->d.merge_buckets ? 1 : distinct;
        nrec += here;
        colliding += distinct > 1;
        if (here > maxrec) maxrec = here;
    }
    int W = d->texture_width;
    double texels = (double)nrec * SP_CELL_RECORD_TEXELS;
    if (texels >= SP_FLOAT_EXACT_INT)
        return sp__fail(SP_ERR_LIMIT, "cell records = %lld: %.0f texels, must be < %d (float texel indices)",
                        (long long)nrec, texels, SP_FLOAT_EXACT_INT);
    int rh = (int)ceil(texels / W);
    if (rh < 1) rh = 1;
    if (rh > d->max_texture_size)
        return sp__fail(SP_ERR_LIMIT,
                        "cell records need %d x %d texels: height %d exceeds max_texture_size = %d", W, rh, rh,
                        d->max_texture_size);
    size_t rn = (size_t)W * rh * 4;
    if (c->records_cap < rn) {
        float *p = realloc(c->records, rn * sizeof(float));
        if (!p) return sp__fail(SP_ERR_OUT_OF_MEMORY, "sp_hash_build: cell records of %zu floats", rn);
        c->records = p;
        c->records_cap = rn;
    }
    memset(c->records, 0, rn * sizeof(float));
    int64_t r = 0;
    for (int b = 0; b < nb; ++b) {
        int off = start[b], cnt = start[b + 1] - start[b];
        c->table[4 * (size_t)b] = (float)r;
        if (cnt == 0) continue;
        int first = (int)r;
        if (c->d.merge_buckets) {
            int distinct = 1;
            for (int k = 1; k < cnt; ++k) distinct += !sp__same_cell(e + off + k - 1, e + off + k);
            sp__record(d, sphere, e + off, cnt, distinct, ppool, vpool,
                       c->records + 4 * (size_t)SP_CELL_RECORD_TEXELS * (size_t)r);
            ++r;
        } else {
            int k0 = 0;
            for (int k = 1; k <= cnt; ++k) {
                if (k < cnt && sp__same_cell(e + off + k - 1, e + off + k)) continue;
                sp__record(d, sphere, e + off + k0, k - k0, 1, ppool, vpool,
                           c->records + 4 * (size_t)SP_CELL_RECORD_TEXELS * (size_t)r);
                ++r;
                k0 = k;
            }
        }
        c->table[4 * (size_t)b + 1] = (float)(r - first);
    }
    sp_hash_cells_stats *st = &c->stats;
    st->records = nrec;
    st->colliding_buckets = colliding;
    st->max_records_per_bucket = maxrec;
    st->table_width = table_width;
    st->table_height = table_height;
    st->record_width = W;
    st->record_height = rh;
    st->bytes = ((int64_t)table_width * table_height + (int64_t)W * rh) * 4 * (int64_t)sizeof(float);
    st->sphere_radius = sphere;
    st->merge_buckets = c->d.merge_buckets;
    c->built = 1;
    st->build_ms = sp__now_ms() - t0;
    return SP_OK;
}

void sp__cells_free(sp__cells *c)
{
    if (!c) return;
    free(c->table);
    free(c->records);
    free(c->scratch);
    memset(c, 0, sizeof *c);
}

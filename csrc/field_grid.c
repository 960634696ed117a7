/* The field grid of Eq 43 (the F sum of surfpart.sizing.field_grid) in C.
 *
 * The same float64 operations in the same order as the NumPy form, so F is
 * the same bit for bit (tests/study/test_field_grid.py against the NumPy form
 * kept as the reference in surfpart_study.reference.field_grid):
 *   e   = (lo + base s) - a                          per atom and axis
 *   r2  = ((e . Of) + |e|^2) + o2                     Of = 2 s O, o2 = s^2 |O|^2;
 *         e . Of as OpenBLAS' dgemm forms it for K = 3: e0 Of0, then two fused
 *         multiply-adds; |e|^2 as NumPy's axis-1 sum: (e0^2 + e1^2) + e2^2
 *   w   = c (((K q) q) q), q = h^2 - r2 (poly6, Eq 19) or h - sqrt(r2) (spiky)
 *         for the pairs with r2 < h^2 only
 *   F  += the chunk's per-voxel sums (np.bincount: each voxel's weights added
 *         in the order of (atom, offset), from +0, then added to F once per
 *         chunk of `per` atoms).
 * The file is compiled with -ffp-contract=off (the Makefile's flags): the
 * only fused operations are the explicit fma() calls. */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>

#include "internal.h"

/* The sum itself; cloned for CPUs with FMA (the fma() calls become one
 * instruction) and without (libm's fma, the same exact result, slower). */
__attribute__((target_clones("fma", "default"))) static int field_sum(
    const double *atoms, const int64_t *base, int count, const double *lo, double s, const double *Of,
    const double *o2, const int64_t *o_flat, int offsets, const int64_t *strides, int per, int kernel, double h,
    double K, double c, double *F, int64_t voxels, double *G, int64_t *touched, double *r2s, int *near)
{
    const double hh = h * h;
    int64_t o_min = o_flat[0], o_max = o_flat[0];
    for (int j = 1; j < offsets; j++) {
        o_min = o_flat[j] < o_min ? o_flat[j] : o_min;
        o_max = o_flat[j] > o_max ? o_flat[j] : o_max;
    }
    const double *O0 = Of, *O1 = Of + offsets, *O2 = Of + 2 * (size_t)offsets;
    for (int i0 = 0; i0 < count; i0 += per) {
        int i1 = i0 + per < count ? i0 + per : count;
        size_t nt = 0;
        for (int i = i0; i < i1; i++) {
            const int64_t *b = base + 3 * (size_t)i;
            const double *a = atoms + 3 * (size_t)i;
            double e0 = (lo[0] + (double)b[0] * s) - a[0];
            double e1 = (lo[1] + (double)b[1] * s) - a[1];
            double e2 = (lo[2] + (double)b[2] * s) - a[2];
            double ee = (e0 * e0 + e1 * e1) + e2 * e2;
            int64_t bf = b[0] * strides[0] + b[1] * strides[1] + b[2] * strides[2];
            if (bf + o_min < 0 || bf + o_max >= voxels)
                return -1; /* cannot happen: the padding keeps every offset inside */
            /* the pairs within h (np.bincount's weights, in offset order),
             * compacted without a branch */
            int m = 0;
            for (int j = 0; j < offsets; j++) {
                double r2 = fma(e2, O2[j], fma(e1, O1[j], e0 * O0[j]));
                r2 += ee;
                r2 += o2[j];
                r2s[m] = r2;
                near[m] = j;
                m += r2 < hh;
            }
            for (int k = 0; k < m; k++) {
                double r2 = r2s[k], q, w;
                if (kernel == 1)
                    q = h - sqrt(r2);
                else
                    q = hh - r2;
                q = q > 0.0 ? q : 0.0;
                w = q * K;
                w *= q;
                w *= q;
                w *= c;
                int64_t v = bf + o_flat[near[k]];
                double g = G[v];
                touched[nt] = v; /* a voxel's first weight of the chunk: kept for the flush */
                nt += g == 0.0;
                G[v] = g + w;
            }
        }
        for (size_t t = 0; t < nt; t++) {
            int64_t v = touched[t];
            F[v] += G[v];
            G[v] = 0.0;
        }
    }
    return 0;
}

SP_API sp_result sp_field_grid(const double *atoms, const int64_t *base, int count, const double *lo, double s,
                               const double *Of, const double *o2, const int64_t *o_flat, int offsets,
                               const int64_t *strides, int per, int kernel, double h, double K, double c,
                               double *F, int64_t voxels)
{
    if (!atoms || !base || !lo || !Of || !o2 || !o_flat || !strides || !F || count < 0 || offsets < 1 || per < 1 ||
        voxels < 1)
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "sp_field_grid: null array or count < 0, offsets < 1, per < 1");
    double *G = calloc((size_t)voxels, sizeof(double));
    int64_t *touched = malloc(sizeof(int64_t) * (size_t)per * (size_t)offsets);
    double *r2s = malloc(sizeof(double) * (size_t)offsets);
    int *near = malloc(sizeof(int) * (size_t)offsets);
    if (!G || !touched || !r2s || !near) {
        free(G);
        free(touched);
        free(r2s);
        free(near);
        return sp__fail(SP_ERR_OUT_OF_MEMORY, "sp_field_grid: scratch of %lld voxels", (long long)voxels);
    }
    int rc = field_sum(atoms, base, count, lo, s, Of, o2, o_flat, offsets, strides, per, kernel, h, K, c, F, voxels,
                       G, touched, r2s, near);
    free(G);
    free(touched);
    free(r2s);
    free(near);
    if (rc)
        return sp__fail(SP_ERR_OUT_OF_RANGE, "sp_field_grid: an atom's offsets reach outside the %lld voxels",
                        (long long)voxels);
    return SP_OK;
}

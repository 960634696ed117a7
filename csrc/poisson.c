/* The maximal Poisson-disk subset of the mesh seeds (surfpart.seeding,
 * N-SEED-MESH) in C.
 *
 * Luby's parallel maximal independent set with random priorities (a point
 * joins when its priority beats every undecided neighbour's within rho) has
 * one answer: a point is in exactly when no neighbour of higher priority is
 * in. The greedy pass over the points in decreasing priority gives the same
 * set, so this walks that order once and keeps a point when no kept point
 * lies within rho (|p - q|^2 <= rho^2 in float64, the pairs SciPy's
 * cKDTree.query_pairs(rho) finds), the kept points found through a dense grid
 * of cells of side rho (the 27 cells around a point's own). */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>

#include "internal.h"

/* the grid's most cells: beyond it the cells grow (a cell of side >= rho
 * still needs only its 27 neighbours; bigger cells only hold more points) */
#define MAX_CELLS (1 << 22)

SP_API sp_result sp_poisson_greedy(const double *points, int count, const int64_t *order, double rho,
                                   uint8_t *keep)
{
    if (!points || !order || !keep || count < 0 || !(rho > 0.0) || !isfinite(rho))
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "sp_poisson_greedy: null array, count < 0 or rho not > 0");
    if (count == 0)
        return SP_OK;
    double lo[3] = {points[0], points[1], points[2]}, hi[3] = {points[0], points[1], points[2]};
    for (int i = 0; i < count; i++)
        for (int k = 0; k < 3; k++) {
            double x = points[3 * (size_t)i + k];
            if (!isfinite(x))
                return sp__fail(SP_ERR_INVALID_ARGUMENT, "sp_poisson_greedy: point %d is not finite", i);
            lo[k] = x < lo[k] ? x : lo[k];
            hi[k] = x > hi[k] ? x : hi[k];
        }
    /* cells of side s >= rho, padded by one on each side (no bound checks) */
    double s = rho;
    int64_t dim[3];
    for (;;) {
        double cells = 1.0;
        for (int k = 0; k < 3; k++) {
            dim[k] = (int64_t)floor((hi[k] - lo[k]) / s) + 3;
            cells *= (double)dim[k];
        }
        if (cells <= MAX_CELLS)
            break;
        s *= cbrt(cells / MAX_CELLS) * 1.01;
    }
    const int64_t sy = dim[2], sx = dim[1] * dim[2], cells = dim[0] * sx;
    int *start = calloc((size_t)cells + 1, sizeof(int)); /* the sorted points of cell c: start[c]..start[c+1] */
    int *cell = malloc(sizeof(int) * (size_t)count);
    int *rank = malloc(sizeof(int) * (size_t)count);      /* by point: its place in `order` */
    int *srank = malloc(sizeof(int) * (size_t)count);     /* by sorted point */
    int *sidx = malloc(sizeof(int) * (size_t)count);      /* the sorted point's index */
    double *sp = malloc(3 * sizeof(double) * (size_t)count);
    uint8_t *state = calloc((size_t)count, 1);            /* 0 undecided, 1 in, 2 out */
    sp_result rc = SP_OK;
    if (!start || !cell || !rank || !srank || !sidx || !sp || !state) {
        rc = sp__fail(SP_ERR_OUT_OF_MEMORY, "sp_poisson_greedy: a grid of %lld cells for %d points",
                      (long long)cells, count);
        goto done;
    }
    for (int i = 0; i < count; i++)
        rank[i] = -1;
    for (int t = 0; t < count; t++) {
        int64_t i = order[t];
        if (i < 0 || i >= count || rank[i] >= 0) {
            rc = sp__fail(SP_ERR_INVALID_ARGUMENT, "sp_poisson_greedy: order is not a permutation of [0, %d)",
                          count);
            goto done;
        }
        rank[i] = t;
    }
    /* the points sorted by cell (a counting sort), so that a cell's
     * neighbours lie near it in memory */
    for (int i = 0; i < count; i++) {
        const double *p = points + 3 * (size_t)i;
        int64_t x = (int64_t)floor((p[0] - lo[0]) / s) + 1, y = (int64_t)floor((p[1] - lo[1]) / s) + 1,
                z = (int64_t)floor((p[2] - lo[2]) / s) + 1;
        cell[i] = (int)(x * sx + y * sy + z);
        start[cell[i] + 1]++;
    }
    for (int64_t c = 0; c < cells; c++)
        start[c + 1] += start[c];
    for (int i = 0; i < count; i++) {
        int k = start[cell[i]]++;
        sidx[k] = i;
    }
    for (int64_t c = cells; c > 0; c--) /* back to the cells' first points */
        start[c] = start[c - 1];
    start[0] = 0;
    for (int k = 0; k < count; k++) {
        int i = sidx[k];
        srank[k] = rank[i];
        sp[3 * (size_t)k] = points[3 * (size_t)i];
        sp[3 * (size_t)k + 1] = points[3 * (size_t)i + 1];
        sp[3 * (size_t)k + 2] = points[3 * (size_t)i + 2];
    }
    for (int64_t c = 0; c < cells; c++) /* cell[] from here on: by sorted point */
        for (int k = start[c]; k < start[c + 1]; k++)
            cell[k] = (int)c;
    /* sweeps in the sorted order: a point is in when every neighbour
     * within rho that comes before it in `order` is out, and out as soon as
     * one of them is in (the greedy pass's answer, decided out of order); the
     * undecided point first in `order` is decided in every sweep */
    const double rr = rho * rho;
    for (int left = count; left > 0;) {
        for (int k = 0; k < count; k++) {
            if (state[k])
                continue;
            const double *p = sp + 3 * (size_t)k;
            const int r = srank[k];
            int out = 0, blocked = 0;
            for (int dx = -1; dx <= 1 && !out; dx++)
                for (int dy = -1; dy <= 1 && !out; dy++) {
                    int64_t row = cell[k] + dx * sx + dy * sy;
                    for (int j = start[row - 1]; j < start[row + 2] && !out; j++) {
                        if (state[j] == 2 || srank[j] >= r)
                            continue;
                        const double *q = sp + 3 * (size_t)j;
                        double e0 = p[0] - q[0], e1 = p[1] - q[1], e2 = p[2] - q[2];
                        if ((e0 * e0 + e1 * e1) + e2 * e2 <= rr) {
                            out = state[j] == 1;
                            blocked = 1;
                        }
                    }
                }
            if (out || !blocked) {
                state[k] = out ? 2 : 1;
                left--;
            }
        }
    }
    for (int k = 0; k < count; k++)
        keep[sidx[k]] = state[k] == 1;
done:
    free(start), free(cell), free(rank), free(srank), free(sidx), free(sp), free(state);
    return rc;
}

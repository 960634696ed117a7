/* atoms_grid.c - hashed uniform grid for the SPH neighbour search (thesis
 * section 2 needs every atom within the kernel radius h; Mueller et al. 2003
 * use a grid of cell h). Cells are floor(x / h) in 64-bit integers, clamped
 * to +-2^40 so any finite position is accepted (the extent is unbounded); a
 * cell is hashed into 2^k >= 2n buckets, the atoms are counting-sorted by
 * bucket, and a query scans the 27 cells around the atom, comparing the
 * stored cell so that hash collisions never produce a duplicate or a
 * neighbour from a far cell. Build O(n), query O(neighbours). */
#include "atoms_grid.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define SP__CELL_CLAMP 1099511627776.0 /* 2^40 */

static uint32_t cell_hash(int64_t cx, int64_t cy, int64_t cz, uint32_t mask)
{
    uint64_t h = (uint64_t)cx * 73856093u ^ (uint64_t)cy * 19349663u ^ (uint64_t)cz * 83492791u;
    h ^= h >> 29;
    return (uint32_t)h & mask;
}

static int64_t cell_of(float x, double h)
{
    double q = floor((double)x / h);
    if (q > SP__CELL_CLAMP) q = SP__CELL_CLAMP;
    if (q < -SP__CELL_CLAMP) q = -SP__CELL_CLAMP;
    return (int64_t)q;
}

int sp__grid_init(sp__grid *g, int n)
{
    memset(g, 0, sizeof *g);
    uint32_t size = 64;
    while (size < 2u * (uint32_t)n) size <<= 1;
    g->n = n;
    g->mask = size - 1;
    g->start = malloc(((size_t)size + 1) * sizeof(int));
    g->order = malloc((size_t)n * sizeof(int));
    g->cell = malloc(3 * (size_t)n * sizeof(int64_t));
    g->pos = malloc(3 * (size_t)n * sizeof(double));
    g->bucket = malloc((size_t)n * sizeof(uint32_t));
    g->own = malloc(3 * (size_t)n * sizeof(int64_t));
    if (!g->start || !g->order || !g->cell || !g->pos || !g->bucket || !g->own) {
        sp__grid_free(g);
        return -1;
    }
    return 0;
}

void sp__grid_free(sp__grid *g)
{
    free(g->start);
    free(g->order);
    free(g->cell);
    free(g->pos);
    free(g->bucket);
    free(g->own);
    memset(g, 0, sizeof *g);
}

void sp__grid_build(sp__grid *g, const float *x, int n, float hf)
{
    double h = hf;
    size_t nb = (size_t)g->mask + 1;
    memset(g->start, 0, (nb + 1) * sizeof(int));
    for (int i = 0; i < n; ++i) {
        int64_t *c = g->own + 3 * (size_t)i;
        for (int k = 0; k < 3; ++k) c[k] = cell_of(x[3 * i + k], h);
        g->bucket[i] = cell_hash(c[0], c[1], c[2], g->mask);
        g->start[g->bucket[i] + 1]++;
    }
    for (size_t b = 0; b < nb; ++b) g->start[b + 1] += g->start[b]; /* prefix sum */
    /* stable counting sort; start[b] is used as the write cursor and then
     * restored by the shift below */
    for (int i = 0; i < n; ++i) {
        int k = g->start[g->bucket[i]]++;
        g->order[k] = i;
        for (int a = 0; a < 3; ++a) {
            g->cell[3 * (size_t)k + a] = g->own[3 * (size_t)i + a];
            g->pos[3 * (size_t)k + a] = x[3 * i + a];
        }
    }
    memmove(g->start + 1, g->start, nb * sizeof(int));
    g->start[0] = 0;
}

void sp__grid_visit(const sp__grid *g, const float *x, int i, double h, sp__grid_visitor f,
                    void *user)
{
    const int64_t *ci = g->own + 3 * (size_t)i;
    double xi[3] = {x[3 * i], x[3 * i + 1], x[3 * i + 2]}, h2 = h * h;
    for (int dz = -1; dz <= 1; ++dz)
        for (int dy = -1; dy <= 1; ++dy)
            for (int dx = -1; dx <= 1; ++dx) {
                int64_t q[3] = {ci[0] + dx, ci[1] + dy, ci[2] + dz};
                uint32_t b = cell_hash(q[0], q[1], q[2], g->mask);
                for (int k = g->start[b]; k < g->start[b + 1]; ++k) {
                    const int64_t *c = g->cell + 3 * (size_t)k;
                    if (c[0] != q[0] || c[1] != q[1] || c[2] != q[2]) continue;
                    const double *p = g->pos + 3 * (size_t)k;
                    double d[3] = {xi[0] - p[0], xi[1] - p[1], xi[2] - p[2]};
                    double r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                    if (r2 <= h2) f(user, g->order[k], r2, d);
                }
            }
}

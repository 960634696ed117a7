/* atoms_grid.c - uniform grid for the SPH neighbour search (thesis section
 * 2 needs every atom within the kernel radius h; Mueller et al. 2003 use a
 * grid of cell h). Cells are floor(x / h) in 64-bit integers, clamped to
 * +-2^40 so that any finite position is accepted: the extent is unbounded.
 *
 * Every step the bounding box of the atoms is computed. When it spans at
 * most `cap` (>= 4n) cells, the key of an atom is its row-major cell index in
 * the box (dense mode: a query reads 9 rows of 3 adjacent cells, contiguous
 * in the sorted order, so memory access is coherent); otherwise (atoms
 * flying apart) the key is a hash of the cell into `cap` buckets and a query
 * reads the distinct buckets of the 27 cells around the atom. Either way
 * the atoms are counting-sorted by key: build O(n + cap), query
 * O(neighbours). */
#include "atoms_grid.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define SP__CELL_CLAMP 1099511627776.0 /* 2^40 */

static uint32_t cell_hash(int64_t cx, int64_t cy, int64_t cz, uint32_t cap)
{
    uint64_t h = (uint64_t)cx * 73856093u ^ (uint64_t)cy * 19349663u ^ (uint64_t)cz * 83492791u;
    h ^= h >> 29;
    return (uint32_t)h & (cap - 1);
}

static int64_t cell_of(float x, double h)
{
    double q = floor((double)x / h);
    if (q != q) q = 0.0; /* NaN never reaches here from atoms.c; be safe anyway */
    if (q > SP__CELL_CLAMP) q = SP__CELL_CLAMP;
    if (q < -SP__CELL_CLAMP) q = -SP__CELL_CLAMP;
    return (int64_t)q;
}

int sp__grid_init(sp__grid *g, int n)
{
    memset(g, 0, sizeof *g);
    uint32_t cap = 64;
    while (cap < 4u * (uint32_t)n) cap <<= 1;
    g->n = n;
    g->cap = cap;
    g->start = malloc(((size_t)cap + 1) * sizeof(int));
    g->order = malloc((size_t)n * sizeof(int));
    g->pos = malloc(3 * (size_t)n * sizeof(double));
    g->cell = malloc(3 * (size_t)n * sizeof(int64_t));
    g->key = malloc((size_t)n * sizeof(uint32_t));
    if (!g->start || !g->order || !g->pos || !g->cell || !g->key) {
        sp__grid_free(g);
        return -1;
    }
    return 0;
}

void sp__grid_free(sp__grid *g)
{
    free(g->start);
    free(g->order);
    free(g->pos);
    free(g->cell);
    free(g->key);
    memset(g, 0, sizeof *g);
}

void sp__grid_build(sp__grid *g, const float *x, float hf)
{
    double h = hf;
    int n = g->n;
    int64_t lo[3] = {INT64_MAX, INT64_MAX, INT64_MAX}, hi[3] = {INT64_MIN, INT64_MIN, INT64_MIN};
    for (int i = 0; i < n; ++i)
        for (int a = 0; a < 3; ++a) {
            int64_t c = cell_of(x[3 * i + a], h);
            g->cell[3 * (size_t)i + a] = c;
            if (c < lo[a]) lo[a] = c;
            if (c > hi[a]) hi[a] = c;
        }
    double cells = 1.0;
    for (int a = 0; a < 3; ++a) {
        g->lo[a] = lo[a];
        g->dim[a] = hi[a] - lo[a] + 1;
        cells *= (double)g->dim[a];
    }
    g->dense = cells <= (double)g->cap;
    size_t nk = g->cap;
    memset(g->start, 0, (nk + 1) * sizeof(int));
    for (int i = 0; i < n; ++i) {
        const int64_t *c = g->cell + 3 * (size_t)i;
        uint32_t k = g->dense ? (uint32_t)((c[0] - lo[0]) +
                                           g->dim[0] * ((c[1] - lo[1]) + g->dim[1] * (c[2] - lo[2])))
                              : cell_hash(c[0], c[1], c[2], g->cap);
        g->key[i] = k;
        g->start[k + 1]++;
    }
    for (size_t b = 0; b < nk; ++b) g->start[b + 1] += g->start[b]; /* prefix sum */
    /* stable counting sort, start[] as the write cursor; the shift below
     * restores it */
    for (int i = 0; i < n; ++i) {
        int s = g->start[g->key[i]]++;
        g->order[s] = i;
        for (int a = 0; a < 3; ++a) g->pos[3 * (size_t)s + a] = x[3 * i + a];
    }
    memmove(g->start + 1, g->start, nk * sizeof(int));
    g->start[0] = 0;
}

int sp__grid_ranges(const sp__grid *g, int k, int r[54])
{
    const int64_t *c = g->cell + 3 * (size_t)g->order[k];
    int m = 0;
    if (g->dense) {
        int64_t x0 = c[0] - g->lo[0], y0 = c[1] - g->lo[1], z0 = c[2] - g->lo[2];
        int64_t xa = x0 > 0 ? x0 - 1 : 0, xb = x0 + 1 < g->dim[0] ? x0 + 1 : x0;
        for (int64_t z = z0 - 1; z <= z0 + 1; ++z) {
            if (z < 0 || z >= g->dim[2]) continue;
            for (int64_t y = y0 - 1; y <= y0 + 1; ++y) {
                if (y < 0 || y >= g->dim[1]) continue;
                int64_t row = g->dim[0] * (y + g->dim[1] * z);
                int b = g->start[row + xa], e = g->start[row + xb + 1];
                if (b < e) {
                    r[2 * m] = b;
                    r[2 * m + 1] = e;
                    ++m;
                }
            }
        }
        return m;
    }
    uint32_t seen[27];
    int ns = 0;
    for (int dz = -1; dz <= 1; ++dz)
        for (int dy = -1; dy <= 1; ++dy)
            for (int dx = -1; dx <= 1; ++dx) {
                uint32_t b = cell_hash(c[0] + dx, c[1] + dy, c[2] + dz, g->cap);
                int dup = 0;
                for (int s = 0; s < ns; ++s) dup |= seen[s] == b;
                if (dup) continue;
                seen[ns++] = b;
                if (g->start[b] < g->start[b + 1]) {
                    r[2 * m] = g->start[b];
                    r[2 * m + 1] = g->start[b + 1];
                    ++m;
                }
            }
    return m;
}

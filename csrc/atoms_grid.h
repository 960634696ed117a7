/* atoms_grid.h - the neighbour search of the SPH atoms (atoms.c): a hashed
 * uniform grid of cell = kernel radius, rebuilt by counting sort every step.
 * Internal to the library. */
#ifndef SURFPART_ATOMS_GRID_H
#define SURFPART_ATOMS_GRID_H

#include <stdint.h>

typedef struct sp__grid {
    int n;              /* atoms */
    uint32_t mask;      /* buckets - 1 (a power of two >= 2n) */
    int *start;         /* mask + 2 entries: bucket b holds order[start[b] .. start[b+1]) */
    int *order;         /* atom indices sorted by bucket */
    int64_t *cell;      /* 3n: cell coordinates, in sorted order */
    double *pos;        /* 3n: positions, in sorted order */
    uint32_t *bucket;   /* n: bucket of atom i (scratch) */
    int64_t *own;       /* 3n: cell of atom i, by atom index */
} sp__grid;

/* Called for every atom j with |x_i - x_j| <= h (i itself included, r2 = 0):
 * dx = x_i - x_j in double. */
typedef void (*sp__grid_visitor)(void *user, int j, double r2, const double dx[3]);

int sp__grid_init(sp__grid *g, int n);  /* 0 on success */
void sp__grid_free(sp__grid *g);
/* Counting sort of the n atoms at x (3n floats) into cells of size h. */
void sp__grid_build(sp__grid *g, const float *x, int n, float h);
/* The 27-cell scan around atom i: every atom within h, each once. */
void sp__grid_visit(const sp__grid *g, const float *x, int i, double h, sp__grid_visitor f,
                    void *user);

#endif

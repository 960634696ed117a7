/* atoms_grid.h - the neighbour search of the SPH atoms (atoms.c): a uniform
 * grid of cell = kernel radius, rebuilt by counting sort every step.
 * Internal to the library. */
#ifndef SURFPART_ATOMS_GRID_H
#define SURFPART_ATOMS_GRID_H

#include <stdint.h>

typedef struct sp__grid {
    int n;              /* atoms */
    uint32_t cap;       /* key slots: a power of two >= 4n */
    int dense;          /* 1: keys are row-major cells of the bounding box */
    int64_t lo[3], dim[3]; /* dense mode: first cell and cells per axis */
    int *start;         /* cap + 1: key b holds sorted slots start[b] .. start[b+1] */
    int *order;         /* n: atom index of each sorted slot */
    double *pos;        /* 3n: positions, in sorted order */
    int64_t *cell;      /* 3n: cell of each atom, by atom index */
    uint32_t *key;      /* n: key of each atom, by atom index */
} sp__grid;

int sp__grid_init(sp__grid *g, int n);  /* 0 on success */
void sp__grid_free(sp__grid *g);
/* Counting sort of the n atoms at x (3n floats) into cells of size h. */
void sp__grid_build(sp__grid *g, const float *x, float h);
/* The candidate neighbours of sorted slot k: writes up to 27 ranges
 * [r[2i], r[2i+1]) of sorted slots and returns their number. Every atom
 * within h of slot k lies in exactly one range; the ranges do not overlap
 * (the caller still tests the distance). */
int sp__grid_ranges(const sp__grid *g, int k, int r[54]);

#endif

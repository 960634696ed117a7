/* approx_internal.h - the per-cell records of 3.8 shared by
 * hash.c (which builds them in sp_hash_build) and surface.c (which uploads
 * them). Not installed. */
#ifndef SURFPART_APPROX_INTERNAL_H
#define SURFPART_APPROX_INTERNAL_H

#include "internal.h"

typedef struct sp__cells {
    sp_hash_cells_desc d;      /* as set by sp_hash_set_cells */
    int built;                 /* records match the last sp_hash_build */
    float *table;              /* table_width * table_height * 4 */
    float *records;            /* record_width * record_height * 4 */
    size_t records_cap;        /* floats allocated */
    void *scratch;             /* per pool entry sort keys */
    size_t scratch_cap;        /* bytes allocated */
    sp_hash_cells_stats stats;
} sp__cells;

/* Builds the records from the hash's pools (called by sp_hash_build after
 * the counting sort): start[b] .. start[b + 1] are bucket b's pool
 * entries, ppool / vpool the pools (xyz, index) / (xyz, key), cells the grid
 * cell (3 floats) of each pool entry. */
sp_result sp__cells_build(sp__cells *c, const sp_hash_desc *d, int table_width, int table_height,
                          const int *start, const float *ppool, const float *vpool,
                          const float *cells);
void sp__cells_free(sp__cells *c);

/* The records of a hash (NULL if none were built by its last build). */
const sp__cells *sp__hash_cells(sp_hash *hash);

#endif

/* neighbours_internal.h - state of the image-space neighbour search,
 * shared by neighbours.c (passes 1-2, Eq 47) and dispersion.c (Eq 48). */
#ifndef SURFPART_NEIGHBOURS_INTERNAL_H
#define SURFPART_NEIGHBOURS_INTERNAL_H

#include "surface_internal.h"

#define SP_MAX_LAYERS 4   /* depth-peeled pass-1 layers: pass 2's targets, at most 4 in SM 3.0 */

struct sp_neighbours {
    sp_surface *surface;
    sp_neighbours_desc desc;
    sp_texture *image[SP_MAX_LAYERS]; /* pass 1, one per layer: position, index */
    sp_texture *accum[SP_MAX_LAYERS]; /* pass 2, one per layer: force, density (scatter only; NULL for gather) */
    sp_texture *repulsion_alt;/* the other half of the P_repulsion ping-pong */
    sp_program *positions[SP_MAX_LAYERS];  /* pass 1 of each layer (k >= 1: peeled, positions_peel.frag) */
    sp_program *repulsion, *integrate, *dispersion;
    sp_program *gather;       /* SP_SEARCH_GATHER: pass 2 and Eq 47 in one; else NULL */
    float centre[3], bound;
    int have_bounds;
    float ortho[16];
    float pixels_per_unit;
    uint32_t rng;
    sp_neighbours_stats stats;
    struct sp__pass1 *pass1_cs; /* pass1 = SP_PASS1_COMPUTE (csrc/compute_pass1.c); else NULL */
};

#endif

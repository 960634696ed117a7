/* neighbours_internal.h - state of the image-space neighbour search,
 * shared by neighbours.c (passes 1-2, Eq 47) and dispersion.c (Eq 48). */
#ifndef SURFPART_NEIGHBOURS_INTERNAL_H
#define SURFPART_NEIGHBOURS_INTERNAL_H

#include "surface_internal.h"

struct sp_neighbours {
    sp_surface *surface;
    sp_neighbours_desc desc;
    sp_texture *image;        /* pass 1: position, index */
    sp_texture *accum;        /* pass 2: force, density (scatter only; NULL for gather) */
    sp_texture *repulsion_alt;/* the other half of the P_repulsion ping-pong */
    sp_program *positions, *repulsion, *integrate, *dispersion;
    sp_program *gather;       /* SP_SEARCH_GATHER: pass 2 and Eq 47 in one (issue 16); else NULL */
    float centre[3], bound;
    int have_bounds;
    float ortho[16];
    float pixels_per_unit;
    uint32_t rng;
    sp_neighbours_stats stats;
};

#endif

/* surface_internal.h - the surface-particle state shared by surface.c
 * (seeding, constraint pass) and the passes over it (render.c, raycast.c,
 * dispersion.c, neighbours.c). The probes (adapt.c) sit below it, behind
 * probe_internal.h. */
#ifndef SURFPART_SURFACE_INTERNAL_H
#define SURFPART_SURFACE_INTERNAL_H

#include "gl.h"
#include "probe_internal.h"

struct sp_surface {
    sp_context *ctx;
    sp_surface_desc desc;
    int width, height;            /* particle texture size */
    int cur;                      /* index of the current position texture */
    sp_texture *position[2];      /* ping-pong: xyz, status */
    sp_texture *velocity;         /* xyz, F */
    sp_texture *normal;           /* xyz, |F^x| */
    sp_texture *repulsion;        /* xyz P_repulsion */
    sp_texture *table, *pool_pos, *pool_vel;
    int have_hash;
    float cell_size, offset, hash_size, query_radius, pool_count;
    int64_t max_bucket;     /* of the hash last uploaded (the loop budget check) */
    sp_program *constraint;
    sp_program *sprite;
    sp_surface_stats stats;
    float *staging;               /* reused host buffer for uploads */
    size_t staging_floats;
    /* the approximation of 3.8 (sp_surface_set_approx); zero: exact */
    sp_approx_desc approx;
    sp_texture *records;          /* cell records (csrc/approx.c), approx modes only */
    int cells_uploaded;           /* the table's z, w and the records match the last hash */
    float sphere_radius, cell_volume, cells_merged;
    /* probes for components no particle has found (csrc/adapt.c) */
    sp__probe probe;              /* probe.desc.probes_per_step 0: off */
    struct sp__render_cs *render_cs; /* camera.rasteriser = compute (csrc/compute_render.c); else NULL */
    struct sp__vertex_order *vorder; /* sp_surface_set_vertex_order (csrc/vertex_order.c); NULL: seeded */
};

/* u_state_size and u_count of particle_state.glsl. */
void sp__surface_state_uniforms(sp_surface *s, sp_program *p);
sp_result sp__surface_staging(sp_surface *s, size_t floats);
/* The sprite program (render.c), compiled on first use. */
sp_result sp__surface_sprite_program(sp_surface *s, sp_program **out);
/* The spatial hash's uniforms and textures (units 2-4) of atom_lookup.glsl. */
void sp__set_hash_uniforms(sp_surface *s, sp_program *p);
/* Runs one fullscreen or points draw and counts it in the stats. */
sp_result sp__surface_draw(sp_surface *s, sp_program *p, sp_texture **t, int n, const sp_draw_desc *d);
/* csrc/vertex_order.c: after each constraint step (a re-sort when due, its
 * ms in *ms), after seeding (the ids back to the identity), at destroy. */
sp_result sp__vertex_order_after_step(sp_surface *s, double *ms);
void sp__vertex_order_seeded(sp_surface *s);
void sp__vertex_order_destroy(sp_surface *s);
#endif

/* probe_internal.h - the probes of csrc/adapt.c (4.2 "Disconnected
 * components and new holes", DEVIATIONS N-PROBE-1, N-ADAPT-1) as a module
 * below the surface: surface.c owns one sp__probe and calls these; adapt.c
 * knows nothing of sp_surface (the dependency goes one way, surface.c ->
 * adapt.c). */
#ifndef SURFPART_PROBE_INTERNAL_H
#define SURFPART_PROBE_INTERNAL_H

#include "gl.h"

typedef struct sp__probe {
    sp_probe_desc desc;           /* probes_per_step 0: off */
    sp_texture *occupancy;        /* particles per occupancy bucket, RGBA16F */
    sp_program *pass;             /* the occupancy pass */
    int occ_width, occ_height;
    int alive_pending;            /* adapt: desc.alive is applied at the next step */
} sp__probe;

/* The defaults (sp_probe_desc_defaults) and the bounds of `in` for
 * `particle_count` particles, resolved into *out; off (probes_per_step 0)
 * is all zero. */
sp_result sp__probe_resolve(const sp_probe_desc *in, int particle_count, sp_probe_desc *out);
/* 1 if the constraint program built for `a` serves `b` (both on, same
 * defines and table): a change of uniforms only. */
int sp__probe_same_program(const sp_probe_desc *a, const sp_probe_desc *b);
/* The constraint program's SP_PROBE defines, appended at `defines` (at most
 * `size` bytes); nothing when off. */
void sp__probe_defines(const sp_probe_desc *d, char *defines, size_t size);
/* How many times a probing particle walks its buckets: a probe evaluates F
 * at newton_steps + 1 more points; 1 when off. */
int64_t sp__probe_walks(const sp_probe_desc *d);
/* Creates the occupancy texture and pass for p->desc (releasing the old
 * ones first); nothing when off. Counts the build in stats. On failure
 * the probe holds nothing. */
sp_result sp__probe_allocate(sp__probe *p, sp_context *ctx, sp_surface_stats *stats);
void sp__probe_release(sp__probe *p);
/* Before one constraint step: the occupancy pass over `count` particles of
 * `position` (a state texture of state_size[0] x state_size[1] texels),
 * counted in stats, then its uniforms on `constraint`; nothing when off. */
sp_result sp__probe_before_step(sp__probe *p, sp_context *ctx, sp_texture *position, const float state_size[2],
                                int count, sp_program *constraint, sp_surface_stats *stats);

#endif

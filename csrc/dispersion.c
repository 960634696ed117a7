/* dispersion.c - global dispersion (3.3.3, 3.7.4): one stochastic
 * redistribution event over all particles (glsl/dispersion.frag), using the
 * densities of the last neighbour step. The program is compiled on the first
 * event, so a scene without dispersion pays nothing for it. */
#include "neighbours_internal.h"

#include <stdio.h>

/* DEVIATIONS N-DISP-1: the inward tilt of the new place, in units of h' along
 * -n_j before normalising (a free constant: with 0 the new place often has
 * F = 0 and the particle is lost; 0.5 puts it about 0.45 h' inside) */
#define SP_DISPERSION_TILT 0.5f

sp_result sp_neighbours_disperse(sp_neighbours *n)
{
    SP_CHECK_PTR(n);
    sp_surface *s = n->surface;
    sp_context *ctx = s->ctx;
    SP_TRY(sp__bind(ctx));
    if (n->stats.steps == 0)
        return sp__fail(SP_ERR_STATE, "sp_neighbours_disperse: no densities yet (run sp_neighbours_step first)");
    if (!n->dispersion) {
        SP_TRY(sp_program_create(ctx, "fullscreen.vert", "dispersion.frag", NULL, &n->dispersion));
        s->stats.program_builds++;
    }
    double t0 = sp__now_ms();
    sp_program *p = n->dispersion;
    float event = (float)(n->stats.dispersion_events % 65536);
    float seed = (float)(n->desc.seed % 65536);
    sp__surface_state_uniforms(s, p);
    sp_program_set_float(p, "u_radius", 1, &n->desc.radius);
    sp_program_set_float(p, "u_strength", 1, &n->desc.strength);
    sp_program_set_float(p, "u_factor", 1, &n->desc.dispersion_factor);
    sp_program_set_float(p, "u_event", 1, &event);
    sp_program_set_float(p, "u_seed", 1, &seed);
    /* N-DISP-1: the offset from j tilted into the surface by this much of
     * j's normal (0: Figure 37's tangent plane, as printed) */
    float tilt = n->desc.tangent_plane_dispersion ? 0.0f : SP_DISPERSION_TILT;
    sp_program_set_float(p, "u_tilt", 1, &tilt);
    /* 1: onto j itself (3.3.3's original placement, Figure 37's comparison) */
    float exact = n->desc.dispersion_exact ? 1.0f : 0.0f;
    sp_program_set_float(p, "u_exact", 1, &exact);
    sp_program_set_texture(p, "u_position", 0, s->position[s->cur]);
    sp_program_set_texture(p, "u_normal", 1, s->normal);
    sp_program_set_texture(p, "u_repulsion", 2, s->repulsion);
    sp_texture *targets[2] = {s->position[1 - s->cur], n->repulsion_alt};
    sp_draw_desc d = {0};
    d.primitive = SP_PRIMITIVE_FULLSCREEN;
    sp_result r = sp__surface_draw(s, p, targets, 2, &d);
    sp_program_set_texture(p, "u_position", 0, NULL);
    sp_program_set_texture(p, "u_repulsion", 2, NULL);
    if (r != SP_OK) return sp__fail(r, "dispersion pass: %s", sp_last_error());
    s->cur = 1 - s->cur;
    sp_texture *tmp = s->repulsion;
    s->repulsion = n->repulsion_alt;
    n->repulsion_alt = tmp;
    s->stats.passes++;
    n->stats.dispersion_events++;
    n->stats.draw_calls++;
    if (s->desc.timing) {
        ctx->gl.Finish();
        n->stats.dispersion_ms += sp__now_ms() - t0;
    }
    return SP_OK;
}

/* compute_render.c - the display render of render.c (3.6.1; lit, culled
 * discs of glsl/sprite.*) by compute rasterisation (sp_camera.rasteriser =
 * SP_RASTER_COMPUTE; DEVIATIONS N-COMPUTE-RENDER, outside the Shader Model
 * 3.0 profile): glsl/raster.comp keeps the front-most disc per pixel by two
 * 32-bit atomicMin passes (24-bit depth, then the index at equal depth) and
 * shades the winner into the target (RGBA8, RGBA16F or RGBA32F) with
 * sprite.frag's arithmetic. Programs are built on first use, once per
 * target format. */
#include "compute.h"
#include "surface_internal.h"

#include <stdio.h>
#include <stdlib.h>

struct sp__render_cs {
    sp__cs cs[3];     /* by sp_format of the target; stage[0] == 0: not built */
};

void sp__render_compute_destroy(sp_surface *s)
{
    if (!s->render_cs) return;
    for (int f = 0; f < 3; ++f) sp__cs_release(&s->render_cs->cs[f]);
    free(s->render_cs);
    s->render_cs = NULL;
}

sp_result sp__render_compute(sp_surface *s, const sp_camera *c, sp_texture *target)
{
    sp_context *ctx = s->ctx;
    SP_TRY(sp__compute_require(ctx, "camera.rasteriser = 1 (compute)"));
    if (target->format < 0 || target->format > 2)
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "target format %d: not an sp_format", target->format);
    if (!s->render_cs) {
        s->render_cs = calloc(1, sizeof *s->render_cs);
        if (!s->render_cs) return sp__fail(SP_ERR_OUT_OF_MEMORY, "compute render: out of memory");
    }
    sp__cs *cs = &s->render_cs->cs[target->format];
    if (!cs->stage[0]) {
        static const char *fmt[3] = {"rgba32f", "rgba16f", "rgba8"};
        char defines[64];
        snprintf(defines, sizeof defines, "#define SP_TARGET_FORMAT %s\n", fmt[target->format]);
        sp_result r = sp__cs_create(ctx, "raster.comp", defines, cs);
        if (r != SP_OK) return r;
        s->stats.program_builds += 3;
    }
    double t0 = sp__now_ms();
    float view[16], proj[16];
    double aspect = (double)target->width / target->height;
    sp__view_matrix(c, view);
    sp__projection_matrix(c, aspect, proj);
    double l[3] = {c->light_dir[0], c->light_dir[1], c->light_dir[2]};
    sp__normalize(l);
    float lf[3] = {(float)l[0], (float)l[1], (float)l[2]};
    float mode = (float)c->mode;
    float bg[4] = {c->background[0], c->background[1], c->background[2], 0.0f};
    float maxps = ctx->info.max_point_size;
    SP_TRY(sp__cs_prepare(cs, target, bg));
    for (int k = 0; k < 3; ++k) {
        GLuint p = cs->stage[k];
        sp__cs_set_int2(cs, p, "u_state_size", s->width, s->height);
        sp__cs_set_int(cs, p, "u_count", s->desc.particle_count);
        sp__cs_set_mat4(cs, p, "u_view", view);
        sp__cs_set_mat4(cs, p, "u_projection", proj);
        sp__cs_set_int2(cs, p, "u_target_size", target->width, target->height);
        sp__cs_set_float(cs, p, "u_sprite_radius", 1, &c->sprite_radius);
        sp__cs_set_float(cs, p, "u_max_point_size", 1, &maxps);
        sp__cs_set_float(cs, p, "u_eye", 3, c->eye);
        sp__cs_set_float(cs, p, "u_light_dir", 3, lf);
        sp__cs_set_float(cs, p, "u_colour", 3, c->colour);
        sp__cs_set_float(cs, p, "u_mode", 1, &mode);
        sp__cs_set_float(cs, p, "u_threshold", 1, &s->desc.threshold);
        sp__cs_set_float(cs, p, "u_density_ref", 1, &c->density_ref);
        sp__cs_set_texture(cs, p, "u_position", 0, s->position[s->cur]);
        sp__cs_set_texture(cs, p, "u_normal", 1, s->normal);
        sp__cs_set_texture(cs, p, "u_velocity", 2, s->velocity);
        sp__cs_set_texture(cs, p, "u_repulsion", 3, s->repulsion);
    }
    SP_TRY(sp__cs_run(cs, s->desc.particle_count, target, 0));
    s->stats.passes++;
    if (s->desc.timing) {
        ctx->gl.Finish();
        s->stats.render_ms += sp__now_ms() - t0;
    }
    return SP_OK;
}

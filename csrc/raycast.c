/* raycast.c - the iso-surface F = T ray-cast at a camera through the
 * uploaded spatial hash (glsl/raycast.frag): the picture of the visible
 * surface the rendered particles should cover (coverage; not a
 * thesis pass). Its program is built on the first sp_raycast_create, so a
 * run that never measures coverage never compiles it. */
#include "surface_internal.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

struct sp_raycaster {
    sp_surface *surface;
    sp_program *program;
};

sp_result sp_raycaster_create(sp_surface *s, sp_raycaster **out)
{
    SP_CHECK_PTR(out);
    *out = NULL;
    SP_CHECK_PTR(s);
    SP_TRY(sp__bind(s->ctx));
    char defines[256];
    snprintf(defines, sizeof defines,
             "#define SP_HASH_METHOD %d\n#define SP_COLLISION_FILTER %d\n#define SP_SURFACE_KERNEL %d\n"
             "#define SP_HASH_FUNCTION %d\n",
             s->desc.hash_method, s->desc.no_collision_filter ? 0 : 1, s->desc.kernel, s->desc.hash_function);
    sp_raycaster *r = calloc(1, sizeof *r);
    if (!r) return sp__fail(SP_ERR_OUT_OF_MEMORY, "sp_raycaster_create: out of memory");
    r->surface = s;
    sp_result res = sp_program_create(s->ctx, "fullscreen.vert", "raycast.frag", defines, &r->program);
    if (res != SP_OK) {
        free(r);
        return res;
    }
    s->stats.program_builds++;
    *out = r;
    return SP_OK;
}

void sp_raycaster_destroy(sp_raycaster *r)
{
    if (!r) return;
    sp_program_destroy(r->program);
    free(r);
}

sp_result sp_raycaster_render(sp_raycaster *r, const sp_camera *camera, const sp_raycast_desc *desc,
                              sp_texture *target, sp_raycast_info *info)
{
    SP_CHECK_PTR(r);
    SP_CHECK_PTR(camera);
    SP_CHECK_PTR(desc);
    SP_CHECK_PTR(target);
    sp_surface *s = r->surface;
    if (!s->have_hash)
        return sp__fail(SP_ERR_STATE, "sp_raycaster_render: no hash uploaded (call sp_surface_set_hash first)");
    SP_TRY(sp__bind(s->ctx));
    sp_camera c = *camera;
    sp_camera_defaults(&c);
    const float *vecs[] = {c.eye, c.target, c.up};
    for (int i = 0; i < 3; ++i)
        if (!sp__all_finite(vecs[i], 3))
            return sp__fail(SP_ERR_INVALID_ARGUMENT, "camera: eye, target and up must be finite");
    if (!(c.fov_y_degrees > 0 && c.fov_y_degrees < 180))
        return sp__fail(SP_ERR_OUT_OF_RANGE, "camera.fov_y_degrees = %g: must be in (0, 180)", (double)c.fov_y_degrees);
    if (!(c.near_plane > 0 && isfinite(c.near_plane)))
        return sp__fail(SP_ERR_OUT_OF_RANGE, "camera.near_plane = %g: must be > 0", (double)c.near_plane);
    if (!sp__all_finite(desc->centre, 3))
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "raycast desc.centre: not finite");
    if (!(isfinite(desc->radius) && desc->radius > 0))
        return sp__fail(SP_ERR_OUT_OF_RANGE, "raycast desc.radius = %g: the sphere holding F > 0 needs a finite "
                                             "radius > 0", (double)desc->radius);
    float step = desc->step != 0 ? desc->step : s->desc.radius / 8.0f;
    if (!(isfinite(step) && step > 0))
        return sp__fail(SP_ERR_OUT_OF_RANGE, "raycast desc.step = %g: must be finite and > 0 (0: h / 8)",
                        (double)desc->step);
    double f[3] = {c.target[0] - c.eye[0], c.target[1] - c.eye[1], c.target[2] - c.eye[2]};
    if (f[0] * f[0] + f[1] * f[1] + f[2] * f[2] <= 0)
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "camera: eye and target coincide");
    double sd[3], ud[3];
    sp__camera_basis(&c, f, sd, ud);

    /* Steps the chord through the sphere needs, and what the loop budget
     * allows: each field evaluation walks (8 corners for method B, else 1)
     * x (1 + the largest bucket) iterations, 9 more evaluations refine a hit
     * (sp_context_info.loop_budget, HARD_CASES BUG-LOOP-LIMIT). A step too
     * short for the budget is lengthened so the whole chord is marched. */
    double need = ceil(2.0 * desc->radius / step) + 1.0;
    double allowed = 1e9;
    int budget = s->ctx->info.loop_budget;
    if (budget > 0) {
        double corners = s->desc.hash_method == SP_HASH_B ? 8.0 : 1.0;
        double per = corners * (1.0 + (double)s->max_bucket) + 1.0;
        allowed = floor(((double)budget - 64.0) / per) - 9.0;
        if (allowed < 2.0)
            return sp__fail(SP_ERR_LIMIT, "raycast: the largest bucket (%lld elements) leaves no march steps "
                                          "inside the renderer's loop budget (%d)", (long long)s->max_bucket, budget);
    }
    double steps = need;
    if (need > allowed) {
        steps = allowed;
        step = (float)(2.0 * desc->radius / (allowed - 1.0));
    }

    double t0 = sp__now_ms();
    sp_program *p = r->program;
    sp__set_hash_uniforms(s, p);
    float size[2] = {(float)target->width, (float)target->height};
    double th = tan(c.fov_y_degrees * M_PI / 360.0);
    float tn[2] = {(float)(th * target->width / target->height), (float)th};
    float fv[3] = {(float)f[0], (float)f[1], (float)f[2]};
    float sv[3] = {(float)sd[0], (float)sd[1], (float)sd[2]};
    float uv[3] = {(float)ud[0], (float)ud[1], (float)ud[2]};
    float max_steps = (float)steps;
    sp_program_set_float(p, "u_target_size", 2, size);
    sp_program_set_float(p, "u_eye", 3, c.eye);
    sp_program_set_float(p, "u_forward", 3, fv);
    sp_program_set_float(p, "u_right", 3, sv);
    sp_program_set_float(p, "u_up", 3, uv);
    sp_program_set_float(p, "u_tan", 2, tn);
    sp_program_set_float(p, "u_near", 1, &c.near_plane);
    sp_program_set_float(p, "u_centre", 3, desc->centre);
    sp_program_set_float(p, "u_bound", 1, &desc->radius);
    sp_program_set_float(p, "u_step", 1, &step);
    sp_program_set_float(p, "u_max_steps", 1, &max_steps);
    sp_program_set_float(p, "u_radius", 1, &s->desc.radius);
    sp_program_set_float(p, "u_scale", 1, &s->desc.scale);
    sp_program_set_float(p, "u_threshold", 1, &s->desc.threshold);
    sp_draw_desc dd = {0};
    dd.primitive = SP_PRIMITIVE_FULLSCREEN;
    sp_result res = sp__surface_draw(s, p, &target, 1, &dd);
    if (res != SP_OK) return sp__fail(res, "raycast pass: %s", sp_last_error());
    s->stats.passes++;
    if (info) {
        s->ctx->gl.Finish();
        memset(info, 0, sizeof *info);
        info->step = step;
        info->max_steps = (int)steps;
        info->ms = sp__now_ms() - t0;
    }
    return SP_OK;
}

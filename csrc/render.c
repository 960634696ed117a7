/* render.c - point-sprite rendering of the surface particles for display
 * (4.1: "This result can be used for rendering the fluid surface at every
 * step of the simulation"; point sprites: 3.6.4, 3.8.4): a perspective camera,
 * sprites sized in world units, each shaded as a disc facing the surface
 * normal (the normalised gradient of F, from the constraint pass) with
 * diffuse and specular light; or the residual diagnostic |F - T| / T. */
#include "surface_internal.h"
#include "compute.h"

#include <string.h>

void sp_camera_defaults(sp_camera *c)
{
    if (!c) return;
    if (c->up[0] == 0 && c->up[1] == 0 && c->up[2] == 0) c->up[1] = 1.0f;
    if (c->fov_y_degrees == 0) c->fov_y_degrees = 40.0f;
    if (c->near_plane == 0) c->near_plane = 0.1f;
    if (c->far_plane == 0) c->far_plane = 1000.0f;
    if (c->sprite_radius == 0) c->sprite_radius = 0.35f;
    if (c->background[0] == 0 && c->background[1] == 0 && c->background[2] == 0 &&
        !(c->zero_is_value & SP_CAMERA_ZERO_BACKGROUND))
        c->background[0] = c->background[1] = c->background[2] = 1.0f;
    if (c->colour[0] == 0 && c->colour[1] == 0 && c->colour[2] == 0 && !(c->zero_is_value & SP_CAMERA_ZERO_COLOUR)) {
        c->colour[0] = 0.25f;
        c->colour[1] = 0.45f;
        c->colour[2] = 0.85f;
    }
    if (c->density_ref == 0) c->density_ref = 1.0f;
    if (c->light_dir[0] == 0 && c->light_dir[1] == 0 && c->light_dir[2] == 0) {
        c->light_dir[0] = 0.4f;
        c->light_dir[1] = 0.7f;
        c->light_dir[2] = 0.6f;
    }
}

void sp__normalize(double v[3])
{
    double l = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    if (l > 0) v[0] /= l, v[1] /= l, v[2] /= l;
}

static void sp__cross(const double a[3], const double b[3], double o[3])
{
    o[0] = a[1] * b[2] - a[2] * b[1];
    o[1] = a[2] * b[0] - a[0] * b[2];
    o[2] = a[0] * b[1] - a[1] * b[0];
}

/* The camera's forward, side and up unit vectors (gluLookAt's basis). */
void sp__camera_basis(const sp_camera *c, double f[3], double s[3], double u[3])
{
    double up[3] = {c->up[0], c->up[1], c->up[2]};
    for (int k = 0; k < 3; ++k) f[k] = (double)c->target[k] - (double)c->eye[k];
    sp__normalize(f);
    sp__cross(f, up, s);
    sp__normalize(s);
    sp__cross(s, f, u);
}

/* Column-major look-at and perspective matrices, as gluLookAt/gluPerspective. */
void sp__view_matrix(const sp_camera *c, float m[16])
{
    double f[3], s[3], u[3];
    sp__camera_basis(c, f, s, u);
    double e[3] = {c->eye[0], c->eye[1], c->eye[2]};
    memset(m, 0, 16 * sizeof *m);
    m[0] = (float)s[0]; m[4] = (float)s[1]; m[8] = (float)s[2];
    m[1] = (float)u[0]; m[5] = (float)u[1]; m[9] = (float)u[2];
    m[2] = (float)-f[0]; m[6] = (float)-f[1]; m[10] = (float)-f[2];
    m[12] = (float)-(s[0] * e[0] + s[1] * e[1] + s[2] * e[2]);
    m[13] = (float)-(u[0] * e[0] + u[1] * e[1] + u[2] * e[2]);
    m[14] = (float)(f[0] * e[0] + f[1] * e[1] + f[2] * e[2]);
    m[15] = 1.0f;
}

void sp__projection_matrix(const sp_camera *c, double aspect, float m[16])
{
    double t = 1.0 / tan(c->fov_y_degrees * M_PI / 360.0);
    double n = c->near_plane, fa = c->far_plane;
    memset(m, 0, 16 * sizeof *m);
    m[0] = (float)(t / aspect);
    m[5] = (float)t;
    m[10] = (float)((fa + n) / (n - fa));
    m[11] = -1.0f;
    m[14] = (float)(2.0 * fa * n / (n - fa));
}

/* The view, projection and shading uniforms every camera-drawn program
 * (sprites, the mesh) shares: u_view, u_projection, u_eye, u_light_dir
 * (normalised), u_colour. */
void sp__camera_uniforms(sp_program *p, const sp_camera *c, double aspect)
{
    float view[16], proj[16];
    sp__view_matrix(c, view);
    sp__projection_matrix(c, aspect, proj);
    sp_program_set_mat4(p, "u_view", view);
    sp_program_set_mat4(p, "u_projection", proj);
    sp_program_set_float(p, "u_eye", 3, c->eye);
    double l[3] = {c->light_dir[0], c->light_dir[1], c->light_dir[2]};
    sp__normalize(l);
    float lf[3] = {(float)l[0], (float)l[1], (float)l[2]};
    sp_program_set_float(p, "u_light_dir", 3, lf);
    sp_program_set_float(p, "u_colour", 3, c->colour);
}

sp_result sp__check_camera(const sp_camera *c)
{
    SP_TRY(sp__params_check("sp_camera", c));
    double dx = c->target[0] - c->eye[0], dy = c->target[1] - c->eye[1], dz = c->target[2] - c->eye[2];
    if (dx * dx + dy * dy + dz * dz <= 0)
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "camera: eye and target coincide");
    if (c->far_plane <= c->near_plane)
        return sp__fail(SP_ERR_OUT_OF_RANGE, "camera: near_plane = %g, far_plane = %g: need 0 < near < far",
                        (double)c->near_plane, (double)c->far_plane);
    if (c->mode < 0 || c->mode > 2)
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "camera.mode = %d: must be 0 (shaded), 1 (residual) or 2 (density)",
                        c->mode);
    if (c->rasteriser != SP_RASTER_SPRITES && c->rasteriser != SP_RASTER_COMPUTE)
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "camera.rasteriser = %d: must be 0 (sprites) or 1 (compute)",
                        c->rasteriser);
    return SP_OK;
}

sp_result sp_surface_render(sp_surface *s, const sp_camera *camera, sp_texture *target)
{
    SP_CHECK_PTR(s);
    SP_CHECK_PTR(camera);
    SP_CHECK_PTR(target);
    SP_TRY(sp__bind(s->ctx));
    sp_camera c = *camera;
    sp_camera_defaults(&c);
    SP_TRY(sp__check_camera(&c));
    if (c.rasteriser == SP_RASTER_COMPUTE) {
        return sp__render_compute(s, &c, target);   /* its messages name camera.rasteriser */
    }
    double t0 = sp__now_ms();
    sp_program *p;
    SP_TRY(sp__surface_sprite_program(s, &p));
    sp__surface_state_uniforms(s, p);
    sp__camera_uniforms(p, &c, (double)target->width / target->height);
    float vh = (float)target->height, mode = (float)c.mode;
    sp_program_set_float(p, "u_viewport_height", 1, &vh);
    sp_program_set_float(p, "u_sprite_radius", 1, &c.sprite_radius);
    sp_program_set_float(p, "u_mode", 1, &mode);
    sp_program_set_float(p, "u_threshold", 1, &s->desc.threshold);
    sp_program_set_texture(p, "u_position", 0, s->position[s->cur]);
    sp_program_set_texture(p, "u_normal", 1, s->normal);
    sp_program_set_texture(p, "u_velocity", 2, s->velocity);
    sp_program_set_texture(p, "u_repulsion", 3, s->repulsion);
    sp_program_set_float(p, "u_density_ref", 1, &c.density_ref);
    sp_draw_desc dd = {0};
    dd.primitive = SP_PRIMITIVE_POINTS;
    dd.count = s->desc.particle_count;
    dd.clear = 1;
    dd.clear_color[0] = c.background[0];
    dd.clear_color[1] = c.background[1];
    dd.clear_color[2] = c.background[2];
    dd.clear_color[3] = 0.0f;
    dd.depth_test = 1;
    sp_result r = sp__surface_draw(s, p, &target, 1, &dd);
    for (int u = 0; u < 4; ++u) s->sprite->units[u] = NULL;
    if (r != SP_OK) return sp__fail(r, "render pass: %s", sp_last_error());
    s->stats.passes++;
    if (s->desc.timing) {
        s->ctx->gl.Finish();
        s->stats.render_ms += sp__now_ms() - t0;
    }
    return SP_OK;
}

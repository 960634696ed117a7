/* neighbours.c - local repulsion through the two-pass image-space
 * neighbour search of 3.6.4 (Figure 21), and the repulsion velocity of
 * Eq 47, on the GPU:
 *   pass 1: particles as points into an RGBA32F position image, depth test
 *           keeps the front-most per pixel (glsl/positions.*);
 *   pass 2: a point sprite per particle covering its disc of radius h';
 *           each fragment adds Eq 46's force and Eq 45's density for the
 *           particle stored there, by additive blending (glsl/repulsion.*);
 *   then:   each particle reads its own sums back through the stored
 *           projection and integrates P_repulsion (repulsion_integrate.frag).
 * The gather search (SP_SEARCH_GATHER) replaces pass 2 and the
 * read-back by one fullscreen pass: each particle reads the pixels its disc
 * covers and sums Eq 45-46 itself (repulsion_gather.frag).
 * The projection direction changes every step unless fixed_projection is
 * set: with one direction, particles hidden in pass 1 never receive a force
 * (ERRATA; DEVIATIONS N-NEIGH-2). */
#include "neighbours_internal.h"
#include "compute.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void sp_neighbours_desc_defaults(sp_neighbours_desc *d)
{
    if (!d) return;
    if (d->resolution == 0) d->resolution = 512;
    if (d->radius == 0) d->radius = 0.7f;
    if (d->strength == 0) d->strength = 1.0f;
    if (d->damping == 0 && !(d->zero_is_value & SP_NEIGHBOURS_ZERO_DAMPING)) d->damping = 1.0f;
    if (d->dispersion_factor == 0) d->dispersion_factor = 0.5f;
    if (d->seed == 0) d->seed = 1;
    if (d->layers == 0) d->layers = 1;
}



sp_result sp_neighbours_create(sp_surface *surface, const sp_neighbours_desc *desc, sp_neighbours **out)
{
    SP_CHECK_PTR(out);
    *out = NULL;
    SP_CHECK_PTR(surface);
    sp_context *ctx = surface->ctx;
    SP_TRY(sp__bind(ctx));
    sp_neighbours_desc d = {0};
    if (desc) d = *desc;
    sp_neighbours_desc_defaults(&d);
    /* The table's bounds keep Eq 45-46 finite in float: W_spiky(0, h') =
     * 15 / (pi h'^6) is 4.8e18 at h' = 1e-3, and c W(0, h') summed over a
     * pixel's worth of neighbours stays far below FLT_MAX for c <= 1e6. */
    SP_TRY(sp__params_check("sp_neighbours_desc", &d));
    int max = ctx->info.max_texture_size;
    if (d.resolution > max)
        return sp__fail(SP_ERR_LIMIT, "resolution = %d: must be in [16, %d] (GL_MAX_TEXTURE_SIZE)",
                        d.resolution, max);
    const struct { const char *name; int v; } flags[] = {
        {"keep_normal", d.keep_normal}, {"fixed_projection", d.fixed_projection},
        {"accumulate_fp32", d.accumulate_fp32}, {"no_speed_limit", d.no_speed_limit},
        {"front_particle_reads", d.front_particle_reads},
        {"tangent_plane_dispersion", d.tangent_plane_dispersion},
        {"dispersion_exact", d.dispersion_exact}};
    for (size_t i = 0; i < sizeof flags / sizeof *flags; ++i)
        if (flags[i].v != 0 && flags[i].v != 1)
            return sp__fail(SP_ERR_INVALID_ARGUMENT, "%s = %d: must be 0 or 1", flags[i].name, flags[i].v);
    if (d.search != SP_SEARCH_SCATTER && d.search != SP_SEARCH_GATHER)
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "search = %d: must be 0 (SP_SEARCH_SCATTER) or 1 (SP_SEARCH_GATHER)",
                        d.search);
    if (d.search == SP_SEARCH_GATHER && d.accumulate_fp32)
        return sp__fail(SP_ERR_INVALID_ARGUMENT,
                        "accumulate_fp32 = 1 with search = 1 (gather): the gather search has no pass-2 target");
    if (d.layers > 1 && d.front_particle_reads)
        return sp__fail(SP_ERR_INVALID_ARGUMENT,
                        "front_particle_reads = 1 with layers = %d: a peeled image stores each particle once, "
                        "its own sums are read", d.layers);
    if (d.search == SP_SEARCH_GATHER && d.front_particle_reads)
        return sp__fail(SP_ERR_INVALID_ARGUMENT,
                        "front_particle_reads = 1 with search = 1 (gather): every particle sums its own terms");
    if (d.pass1 != SP_PASS1_POINTS && d.pass1 != SP_PASS1_COMPUTE)
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "pass1 = %d: must be 0 (SP_PASS1_POINTS) or 1 (SP_PASS1_COMPUTE)",
                        d.pass1);
    if (d.pass1 == SP_PASS1_COMPUTE) SP_TRY(sp__compute_require(ctx, "pass1 = 1 (compute)"));
    const int gather = d.search == SP_SEARCH_GATHER;
    sp_neighbours *n = calloc(1, sizeof *n);
    if (!n) return sp__fail(SP_ERR_OUT_OF_MEMORY, "sp_neighbours_create: out of memory");
    n->surface = surface;
    n->desc = d;
    n->rng = d.seed;
    if (n->desc.max_speed == 0) n->desc.max_speed = 0.25f * d.radius / surface->desc.dt;
    const int K = d.layers;
    char defines[256], layer_defines[300];
    snprintf(defines, sizeof defines, "#define SP_TANGENTIAL %d\n#define SP_SPEED_LIMIT %d\n#define SP_OWN_PIXEL %d\n",
             d.keep_normal ? 0 : 1, d.no_speed_limit ? 0 : 1, d.front_particle_reads ? 0 : 1);
    /* one image (K = 1) compiles the programs of 3.6.4 unchanged */
    snprintf(layer_defines, sizeof layer_defines, "%s#define SP_LAYERS %d\n", defines, K);
    const char *ldef = K > 1 ? layer_defines : defines;
    /* Pass 1 renders into RGBA32F without blending (a GeForce 6 could); pass 2
     * blends, which that hardware did in FP16 only: RGBA16F unless asked
     * (accumulate_fp32: outside the Shader Model 3.0 profile). */
    /* The gather search has no pass-2 target, sprite or read-back program. */
    sp_result r = SP_OK;
    for (int k = 0; k < K && r == SP_OK; ++k) {
        r = sp_texture_create(ctx, d.resolution, d.resolution, SP_FORMAT_RGBA32F, &n->image[k]);
        if (r == SP_OK && !gather)
            r = sp_texture_create(ctx, d.resolution, d.resolution,
                                  d.accumulate_fp32 ? SP_FORMAT_RGBA32F : SP_FORMAT_RGBA16F, &n->accum[k]);
        char peel[300];
        snprintf(peel, sizeof peel, "%s#define SP_PEEL %d\n", defines, k);
        if (r == SP_OK && d.pass1 == SP_PASS1_POINTS)
            r = sp_program_create(ctx, k ? "positions_peel.vert" : "positions.vert",
                                  k ? "positions_peel.frag" : "positions.frag",
                                  k ? peel : defines, &n->positions[k]);
    }
    if (r == SP_OK)
        r = sp_texture_create(ctx, surface->width, surface->height, surface->desc.format, &n->repulsion_alt);
    if (r == SP_OK && !gather)
        r = sp_program_create(ctx, "repulsion.vert", K > 1 ? "repulsion_layers.frag" : "repulsion.frag", ldef,
                              &n->repulsion);
    if (r == SP_OK && !gather)
        r = sp_program_create(ctx, "fullscreen.vert", "repulsion_integrate.frag", ldef, &n->integrate);
    if (r == SP_OK && gather)
        r = sp_program_create(ctx, "fullscreen.vert", "repulsion_gather.frag", ldef, &n->gather);
    if (r == SP_OK && d.pass1 == SP_PASS1_COMPUTE) r = sp__pass1_compute_create(n);
    if (r != SP_OK) {
        char msg[2048];
        snprintf(msg, sizeof msg, "%s", sp_last_error());
        sp_neighbours_destroy(n);
        return sp__fail(r, "%s", msg);
    }
    surface->stats.program_builds += (d.pass1 == SP_PASS1_POINTS ? K : 0) + (gather ? 1 : 2);
    *out = n;
    return SP_OK;
}

void sp_neighbours_destroy(sp_neighbours *n)
{
    if (!n) return;
    for (int k = 0; k < SP_MAX_LAYERS; ++k) {
        sp_texture_destroy(n->image[k]);
        sp_texture_destroy(n->accum[k]);
        sp_program_destroy(n->positions[k]);
    }
    sp_texture_destroy(n->repulsion_alt);
    sp_program_destroy(n->repulsion);
    sp_program_destroy(n->integrate);
    sp_program_destroy(n->gather);
    sp_program_destroy(n->dispersion);
    sp__pass1_compute_destroy(n);
    free(n);
}

sp_result sp_neighbours_get_desc(sp_neighbours *n, sp_neighbours_desc *out)
{
    SP_CHECK_PTR(n);
    SP_CHECK_PTR(out);
    *out = n->desc;
    return SP_OK;
}

sp_result sp_neighbours_set_bounds(sp_neighbours *n, const float centre[3], float radius)
{
    SP_CHECK_PTR(n);
    SP_CHECK_PTR(centre);
    if (!sp__all_finite(centre, 3)) return sp__fail(SP_ERR_INVALID_ARGUMENT, "centre: not finite");
    if (!isfinite(radius) || radius <= 0)
        return sp__fail(SP_ERR_OUT_OF_RANGE, "radius = %g: the bounding sphere needs a finite radius > 0",
                        (double)radius);
    memcpy(n->centre, centre, sizeof n->centre);
    n->bound = radius;
    n->have_bounds = 1;
    return SP_OK;
}

/* An orthographic world-to-clip matrix looking along `dir` at the cube of
 * half-size `bound` around `centre` (column-major). */
static void sp__ortho(const float centre[3], float bound, const double dir[3], float m[16])
{
    double f[3] = {dir[0], dir[1], dir[2]}, a[3] = {0, 1, 0}, s[3], u[3];
    double l = sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]);
    for (int i = 0; i < 3; ++i) f[i] /= l;
    if (fabs(f[1]) > 0.9) a[0] = 1, a[1] = 0;
    s[0] = f[1] * a[2] - f[2] * a[1];
    s[1] = f[2] * a[0] - f[0] * a[2];
    s[2] = f[0] * a[1] - f[1] * a[0];
    l = sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2]);
    for (int i = 0; i < 3; ++i) s[i] /= l;
    u[0] = s[1] * f[2] - s[2] * f[1];
    u[1] = s[2] * f[0] - s[0] * f[2];
    u[2] = s[0] * f[1] - s[1] * f[0];
    double k = 1.0 / bound;
    /* rows: x = s.(p - c)/b, y = u.(p - c)/b, z = f.(p - c)/b (depth: nearer is smaller) */
    double rows[3][3] = {{s[0], s[1], s[2]}, {u[0], u[1], u[2]}, {f[0], f[1], f[2]}};
    memset(m, 0, 16 * sizeof *m);
    for (int r = 0; r < 3; ++r) {
        double t = 0;
        for (int c = 0; c < 3; ++c) {
            m[c * 4 + r] = (float)(rows[r][c] * k);
            t += rows[r][c] * centre[c];
        }
        m[12 + r] = (float)(-t * k);
    }
    m[15] = 1.0f;
}

/* The next projection direction: uniform on the sphere from the seeded
 * generator (so every particle is in front of its pixel-mates in some
 * steps), or the fixed -z of 3.6.4 as printed. */
static void sp__next_direction(sp_neighbours *n, double dir[3])
{
    if (n->desc.fixed_projection) {
        dir[0] = 0, dir[1] = 0, dir[2] = -1;
        return;
    }
    double z = 2.0 * ((sp__xorshift32(&n->rng) >> 8) / 16777216.0) - 1.0;
    double ph = 2.0 * M_PI * ((sp__xorshift32(&n->rng) >> 8) / 16777216.0);
    double r = sqrt(fmax(0.0, 1.0 - z * z));
    dir[0] = r * cos(ph), dir[1] = r * sin(ph), dir[2] = z;
}

static void sp__common_uniforms(sp_neighbours *n, sp_program *p)
{
    float size[2] = {(float)n->desc.resolution, (float)n->desc.resolution};
    sp__surface_state_uniforms(n->surface, p);
    sp_program_set_mat4(p, "u_ortho", n->ortho);
    sp_program_set_float(p, "u_image_size", 2, size);
    sp_program_set_float(p, "u_radius", 1, &n->desc.radius);
    sp_program_set_float(p, "u_strength", 1, &n->desc.strength);
}

/* The most loop iterations of a ps_3_0 `loop aL, i#` (an integer constant
 * register): the gather window's bound (docs/SM3_PROFILE.md, loop-iterations). */
#define SP_GATHER_MAX_WINDOW 255

/* Eq 47 into the other half of the P_repulsion ping-pong, by the scatter
 * path's read-back pass or the gather pass (uniforms and units shared). */
static sp_result sp__integrate(sp_neighbours *n, sp_program *p, sp_texture *pos)
{
    sp_surface *s = n->surface;
    sp__common_uniforms(n, p);
    sp_program_set_float(p, "u_dt", 1, &s->desc.dt);
    sp_program_set_float(p, "u_damping", 1, &n->desc.damping);
    sp_program_set_float(p, "u_max_speed", 1, &n->desc.max_speed);
    sp_program_set_texture(p, "u_position", 0, pos);
    sp_program_set_texture(p, "u_normal", 1, s->normal);
    sp_program_set_texture(p, "u_repulsion", 2, s->repulsion);
    /* layer k >= 1 on units 3 + 2k (image) and 4 + 2k (accum) */
    static const char *images[SP_MAX_LAYERS] = {"u_image", "u_image1", "u_image2", "u_image3"};
    static const char *accums[SP_MAX_LAYERS] = {"u_accum", "u_accum1", "u_accum2", "u_accum3"};
    for (int k = 0; k < n->desc.layers; ++k) {
        sp_program_set_texture(p, images[k], 3 + 2 * k, n->image[k]);
        if (n->accum[k]) sp_program_set_texture(p, accums[k], 4 + 2 * k, n->accum[k]);
    }
    if (p == n->gather) {
        float window = (float)n->stats.window;
        sp_program_set_float(p, "u_pixels_per_unit", 1, &n->pixels_per_unit);
        sp_program_set_float(p, "u_window", 1, &window);
    }
    sp_draw_desc d3 = {0};
    d3.primitive = SP_PRIMITIVE_FULLSCREEN;
    sp_result r = sp__surface_draw(s, p, &n->repulsion_alt, 1, &d3);
    sp_program_set_texture(p, "u_repulsion", 2, NULL);
    if (r != SP_OK) return r;
    sp_texture *tmp = s->repulsion;
    s->repulsion = n->repulsion_alt;
    n->repulsion_alt = tmp;
    return SP_OK;
}

sp_result sp_neighbours_step(sp_neighbours *n)
{
    SP_CHECK_PTR(n);
    if (!n->have_bounds)
        return sp__fail(SP_ERR_STATE, "sp_neighbours_step: no bounds (call sp_neighbours_set_bounds first)");
    sp_surface *s = n->surface;
    sp_context *ctx = s->ctx;
    SP_TRY(sp__bind(ctx));
    const int gather = n->desc.search == SP_SEARCH_GATHER;
    const int timing = s->desc.timing;
    double t0 = sp__now_ms();
    double dir[3];
    sp__next_direction(n, dir);
    sp__ortho(n->centre, n->bound, dir, n->ortho);
    n->pixels_per_unit = (float)n->desc.resolution / (2.0f * n->bound);
    /* in double, checked before any conversion to int */
    double rpx = (double)n->desc.radius * n->desc.resolution / (2.0 * n->bound);
    if (gather) {
        /* the rows (or columns) of pixels the disc of radius h' (+ the
         * rasteriser's snap) can meet: repulsion_gather.frag's loop bound */
        double window = floor(2.0 * (rpx + 1.0 / 256.0)) + 2.0;
        if (!(window <= SP_GATHER_MAX_WINDOW))
            return sp__fail(SP_ERR_LIMIT,
                            "gather window of %g px exceeds %d (the Shader Model 3.0 loop limit): lower "
                            "resolution (%d) or h' (%g), or raise the bounding radius (%g)",
                            window, SP_GATHER_MAX_WINDOW, n->desc.resolution, (double)n->desc.radius,
                            (double)n->bound);
        n->stats.window = (int)window;
    } else {
        double size = ceil(2.0 * rpx + 1.0 + 1.0 / 64.0);   /* as repulsion.vert */
        if (!(size <= (double)ctx->info.max_point_size))
            return sp__fail(SP_ERR_LIMIT,
                            "pass 2 sprite of %g px exceeds the point size limit %g: lower resolution (%d) or "
                            "h' (%g), or raise the bounding radius (%g)",
                            size, (double)ctx->info.max_point_size, n->desc.resolution, (double)n->desc.radius,
                            (double)n->bound);
        n->stats.point_size = (int)size;
    }
    sp_texture *pos = s->position[s->cur];
    int count = s->desc.particle_count;

    /* pass 1, once per layer: layer k keeps the front-most of the particles
     * layers 0..k-1 did not store at the pixel (positions_peel.frag) */
    const int K = n->desc.layers;
    sp_result r = SP_OK;
    if (n->pass1_cs) {
        r = sp__pass1_compute_run(n, pos);
        if (r != SP_OK) return sp__fail(r, "pass 1 (compute): %s", sp_last_error());
    }
    for (int k = 0; k < K && !n->pass1_cs; ++k) {
        static const char *layers[SP_MAX_LAYERS - 1] = {"u_layer0", "u_layer1", "u_layer2"};
        sp_program *p1 = n->positions[k];
        sp__common_uniforms(n, p1);
        sp_program_set_texture(p1, "u_position", 0, pos);
        for (int j = 0; j < k; ++j) sp_program_set_texture(p1, layers[j], 1 + j, n->image[j]);
        sp_draw_desc d1 = {0};
        d1.primitive = SP_PRIMITIVE_POINTS;
        d1.count = count;
        d1.clear = 1;
        d1.clear_color[3] = -1.0f; /* index -1: empty pixel */
        d1.depth_test = 1;
        r = sp__surface_draw(s, p1, &n->image[k], 1, &d1);
        if (r != SP_OK) return sp__fail(r, "pass 1 (positions, layer %d): %s", k, sp_last_error());
    }
    double t1 = t0;
    if (timing) {
        ctx->gl.Finish();
        t1 = sp__now_ms();
        n->stats.pass1_ms += t1 - t0;
    }

    if (gather) {
        /* pass 2 and Eq 47 in one pass */
        r = sp__integrate(n, n->gather, pos);
        if (r != SP_OK) return sp__fail(r, "gather pass (Eq 45-47): %s", sp_last_error());
        if (timing) {
            ctx->gl.Finish();
            double t2 = sp__now_ms();
            n->stats.pass2_ms += t2 - t1;
            n->stats.search_ms += t2 - t0;
        }
        s->stats.passes += K + 1;
        n->stats.steps++;
        n->stats.draw_calls += K + 1;
        return SP_OK;
    }

    /* pass 2 */
    sp__common_uniforms(n, n->repulsion);
    sp_program_set_float(n->repulsion, "u_pixels_per_unit", 1, &n->pixels_per_unit);
    sp_program_set_texture(n->repulsion, "u_position", 0, pos);
    static const char *images[SP_MAX_LAYERS] = {"u_image", "u_image1", "u_image2", "u_image3"};
    for (int k = 0; k < K; ++k) sp_program_set_texture(n->repulsion, images[k], 1 + k, n->image[k]);
    sp_draw_desc d2 = {0};
    d2.primitive = SP_PRIMITIVE_POINTS;
    d2.count = count;
    d2.clear = 1;
    d2.blend = SP_BLEND_ADD;
    r = sp__surface_draw(s, n->repulsion, n->accum, K, &d2);
    if (r != SP_OK) return sp__fail(r, "pass 2 (repulsion): %s", sp_last_error());
    double t2 = sp__now_ms();
    if (timing) {
        ctx->gl.Finish();
        t2 = sp__now_ms();
        n->stats.pass2_ms += t2 - t1;
        n->stats.search_ms += t2 - t0;
    }

    /* Eq 47 */
    r = sp__integrate(n, n->integrate, pos);
    if (r != SP_OK) return sp__fail(r, "repulsion integration (Eq 47): %s", sp_last_error());
    s->stats.passes += K + 2;
    n->stats.steps++;
    n->stats.draw_calls += K + 2;
    if (timing) {
        ctx->gl.Finish();
        n->stats.integrate_ms += sp__now_ms() - t2;
    }
    return SP_OK;
}

sp_result sp_neighbours_read_layer(sp_neighbours *n, int layer, float *image, float *accum)
{
    SP_CHECK_PTR(n);
    if (layer < 0 || layer >= n->desc.layers)
        return sp__fail(SP_ERR_OUT_OF_RANGE, "layer = %d: must be in [0, %d] (layers = %d)", layer,
                        n->desc.layers - 1, n->desc.layers);
    size_t cnt = (size_t)n->desc.resolution * n->desc.resolution * 4u;
    if (accum && !n->accum[layer])
        return sp__fail(SP_ERR_STATE, "accum: the gather search (search = 1) has no pass-2 accumulation; pass NULL");
    if (image) {
        SP_TRY(sp_texture_read(n->image[layer], image, cnt));
        n->surface->stats.bytes_read_back += (int64_t)(cnt * sizeof(float));
    }
    if (accum) {
        SP_TRY(sp_texture_read(n->accum[layer], accum, cnt));
        n->surface->stats.bytes_read_back += (int64_t)(cnt * sizeof(float));
    }
    return SP_OK;
}

sp_result sp_neighbours_read(sp_neighbours *n, float *image, float *accum, float *matrix16)
{
    SP_CHECK_PTR(n);
    SP_TRY(sp_neighbours_read_layer(n, 0, image, accum));
    if (matrix16) memcpy(matrix16, n->ortho, sizeof n->ortho);
    return SP_OK;
}

sp_result sp_neighbours_get_stats(sp_neighbours *n, sp_neighbours_stats *out)
{
    SP_CHECK_PTR(n);
    SP_CHECK_PTR(out);
    *out = n->stats;
    return SP_OK;
}

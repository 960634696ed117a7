/* adapt.c - probes for the parts of the iso-surface that no particle has
 * found (van Kooten 2006, 4.2, on disconnected components and new
 * holes: "it might be the case that no surface particles will ever be
 * positioned on this new surface"). Beyond the thesis, inside the Shader
 * Model 3.0 profile (DEVIATIONS N-PROBE-1):
 *
 *   occupancy pass   every particle as one point (vertex texture fetch of its
 *                    position) at the texel of its occupancy bucket, Eq 52-53
 *                    in float over cells of side cell_size, fp16 additive
 *                    blending: particles per bucket (glsl/occupancy.*)
 *   constraint pass  compiled with SP_PROBE 1 (glsl/constraint.frag): a few
 *                    particles drawn at random start a probe from a random
 *                    atom's sphere onto F = T and move there when it lands
 *                    where the occupancy says no particle is
 *
 * The thesis suggests "to warp surface particles to random positions
 * inside the influence areas of fluid atoms"; a probe is such a particle, searched for and tested within one
 * fragment, so nothing but the particle that moves changes. The CPU sets
 * uniforms only; a scene without probes compiles neither.
 *
 * The surface (surface.c) owns one sp__probe and drives it through
 * probe_internal.h; nothing here reads the surface. */
#include "probe_internal.h"

#include <stdio.h>
#include <string.h>

static int sp__is_prime(int n)
{
    if (n < 2) return 0;
    for (int k = 2; (long long)k * k <= n; ++k)
        if (n % k == 0) return 0;
    return 1;
}

void sp_probe_desc_defaults(sp_probe_desc *d, int particle_count)
{
    if (!d) return;
    /* at most one occupied bucket per particle: a table as large keeps
     * collisions (which only make a probe refuse) rare */
    if (d->hash_size == 0) {
        int n = particle_count > 2 ? particle_count : 2;
        while (!sp__is_prime(n) && n < SP_FLOAT_EXACT_INT / 2) ++n;
        d->hash_size = n;
    }
    if (d->newton_steps == 0) d->newton_steps = 8;
    if (d->accept_below == 0.0f) d->accept_below = 1.0f;
}

void sp__probe_defines(const sp_probe_desc *d, char *defines, size_t size)
{
    if (d->probes_per_step <= 0 || size == 0) return;
    size_t n = strlen(defines);
    if (n < size)
        snprintf(defines + n, size - n, "#define SP_PROBE 1\n#define SP_PROBE_NEWTON %d\n", d->newton_steps);
}

int64_t sp__probe_walks(const sp_probe_desc *d)
{
    return d->probes_per_step > 0 ? d->newton_steps + 2 : 1;
}

int sp__probe_same_program(const sp_probe_desc *a, const sp_probe_desc *b)
{
    return a->probes_per_step > 0 && b->probes_per_step > 0 && a->newton_steps == b->newton_steps &&
           a->hash_size == b->hash_size;
}

void sp__probe_release(sp__probe *p)
{
    sp_texture_destroy(p->occupancy);
    sp_program_destroy(p->pass);
    p->occupancy = NULL;
    p->pass = NULL;
}

static void sp__occupancy_uniforms(const sp__probe *o, sp_program *p)
{
    float size[2] = {(float)o->occ_width, (float)o->occ_height};
    float hash = (float)o->desc.hash_size;
    sp_program_set_float(p, "u_occ_size", 2, size);
    sp_program_set_float(p, "u_occ_hash", 1, &hash);
    sp_program_set_float(p, "u_occ_cell", 1, &o->desc.cell_size);
}

sp_result sp__probe_before_step(sp__probe *o, sp_context *ctx, sp_texture *position, const float state_size[2],
                                int count, sp_program *constraint, sp_surface_stats *stats)
{
    if (o->desc.probes_per_step <= 0) return SP_OK;
    sp_program *p = o->pass;
    float n = (float)count;
    sp_program_set_float(p, "u_state_size", 2, state_size);   /* particle_state.glsl */
    sp_program_set_float(p, "u_count", 1, &n);
    sp__occupancy_uniforms(o, p);
    sp_program_set_texture(p, "u_position", 0, position);
    sp_draw_desc d = {0};
    d.primitive = SP_PRIMITIVE_POINTS;
    d.count = count;
    d.clear = 1;
    d.blend = SP_BLEND_ADD;
    stats->draw_calls++;
    sp_result r = sp_draw(ctx, p, &o->occupancy, 1, &d);
    sp_program_set_texture(p, "u_position", 0, NULL);
    if (r != SP_OK) return sp__fail(r, "occupancy pass: %s", sp_last_error());
    stats->passes++;
    sp__occupancy_uniforms(o, constraint);
    float rate = (float)o->desc.probes_per_step / (float)count;
    sp_program_set_float(constraint, "u_probe_rate", 1, &rate);
    sp_program_set_float(constraint, "u_probe_accept", 1, &o->desc.accept_below);
    float alive = o->alive_pending ? (float)o->desc.alive : -1.0f;
    sp_program_set_float(constraint, "u_adapt", 1, &o->desc.adapt_rate);
    sp_program_set_float(constraint, "u_death_sigma", 1, &o->desc.death_sigma);
    sp_program_set_float(constraint, "u_fission_sigma", 1, &o->desc.fission_sigma);
    sp_program_set_float(constraint, "u_alive_init", 1, &alive);
    o->alive_pending = 0;
    sp_program_set_texture(constraint, "u_occupancy", 6, o->occupancy);
    return SP_OK;
}

sp_result sp__probe_resolve(const sp_probe_desc *desc, int n, sp_probe_desc *out)
{
    sp_probe_desc d = {0};
    if (desc) d = *desc;
    if (d.probes_per_step < 0 || d.probes_per_step > n)
        return sp__fail(SP_ERR_OUT_OF_RANGE, "probe.probes_per_step = %d: must be in [0, particle_count = %d]",
                        d.probes_per_step, n);
    if (d.probes_per_step > 0) {
        sp_probe_desc_defaults(&d, n);
        if (!(d.cell_size > 0.0f) || !(d.cell_size < 1e30f))
            return sp__fail(SP_ERR_OUT_OF_RANGE, "probe.cell_size = %g: must be finite and > 0",
                            (double)d.cell_size);
        if (d.hash_size < 1 || d.hash_size >= SP_FLOAT_EXACT_INT / 2)
            return sp__fail(SP_ERR_OUT_OF_RANGE, "probe.hash_size = %d: must be in [1, %d] (float-exact Eq 53)",
                            d.hash_size, SP_FLOAT_EXACT_INT / 2 - 1);
        if (d.newton_steps < 1 || d.newton_steps > 64)
            return sp__fail(SP_ERR_OUT_OF_RANGE, "probe.newton_steps = %d: must be in [1, 64]", d.newton_steps);
        if (!(d.accept_below >= 1.0f && d.accept_below <= 1e6f))
            return sp__fail(SP_ERR_OUT_OF_RANGE, "probe.accept_below = %g: must be in [1, 1e6] (0: 1)",
                            (double)d.accept_below);
        if (!(d.adapt_rate >= 0.0f && d.adapt_rate <= 1.0f))
            return sp__fail(SP_ERR_OUT_OF_RANGE, "probe.adapt_rate = %g: must be in [0, 1] (0: fixed count)",
                            (double)d.adapt_rate);
        if (d.adapt_rate > 0.0f && !(d.death_sigma > 0.0f && d.death_sigma < 1e30f))
            return sp__fail(SP_ERR_OUT_OF_RANGE, "probe.death_sigma = %g: must be finite and > 0 with adapt",
                            (double)d.death_sigma);
        if (d.adapt_rate > 0.0f && !(d.fission_sigma >= 0.0f && d.fission_sigma < d.death_sigma))
            return sp__fail(SP_ERR_OUT_OF_RANGE, "probe.fission_sigma = %g: must be in [0, death_sigma = %g)",
                            (double)d.fission_sigma, (double)d.death_sigma);
        if (d.alive < 0 || d.alive > n)
            return sp__fail(SP_ERR_OUT_OF_RANGE, "probe.alive = %d: must be in [0, particle_count = %d]",
                            d.alive, n);
    } else {
        memset(&d, 0, sizeof d);
    }
    *out = d;
    return SP_OK;
}

sp_result sp__probe_allocate(sp__probe *o, sp_context *ctx, sp_surface_stats *stats)
{
    sp__probe_release(o);
    const sp_probe_desc *d = &o->desc;
    if (d->probes_per_step <= 0) return SP_OK;
    int max_tex = ctx->info.max_texture_size;
    int w = 1;
    while ((long long)w * w < d->hash_size) ++w;
    if (w > max_tex) w = max_tex;
    int h = (d->hash_size + w - 1) / w;
    if (h > max_tex)
        return sp__fail(SP_ERR_LIMIT, "probe.hash_size = %d: needs %d x %d texels, beyond GL_MAX_TEXTURE_SIZE %d",
                        d->hash_size, w, h, max_tex);
    o->occ_width = w;
    o->occ_height = h;
    sp_result r = sp_texture_create(ctx, w, h, SP_FORMAT_RGBA16F, &o->occupancy);
    if (r == SP_OK) r = sp_program_create(ctx, "occupancy.vert", "occupancy.frag", "", &o->pass);
    if (r == SP_OK) stats->program_builds++;
    if (r != SP_OK) {
        char msg[2048];
        snprintf(msg, sizeof msg, "%s", sp_last_error());
        sp__probe_release(o);
        return sp__fail(r, "%s", msg);
    }
    return SP_OK;
}

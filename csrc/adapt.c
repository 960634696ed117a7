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
 * uniforms only; a scene without probes compiles neither. */
#include "surface_internal.h"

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

void sp__probe_defines(const sp_surface *s, char *defines, size_t size)
{
    if (s->probe.probes_per_step <= 0 || size == 0) return;
    size_t n = strlen(defines);
    if (n < size)
        snprintf(defines + n, size - n, "#define SP_PROBE 1\n#define SP_PROBE_NEWTON %d\n", s->probe.newton_steps);
}

void sp__probe_release(sp_surface *s)
{
    sp_texture_destroy(s->occupancy);
    sp_program_destroy(s->occupancy_pass);
    s->occupancy = NULL;
    s->occupancy_pass = NULL;
}

static void sp__occupancy_uniforms(sp_surface *s, sp_program *p)
{
    float size[2] = {(float)s->occ_width, (float)s->occ_height};
    float hash = (float)s->probe.hash_size;
    sp_program_set_float(p, "u_occ_size", 2, size);
    sp_program_set_float(p, "u_occ_hash", 1, &hash);
    sp_program_set_float(p, "u_occ_cell", 1, &s->probe.cell_size);
}

sp_result sp__probe_before_step(sp_surface *s, sp_program *constraint)
{
    if (s->probe.probes_per_step <= 0) return SP_OK;
    sp_program *p = s->occupancy_pass;
    sp__surface_state_uniforms(s, p);
    sp__occupancy_uniforms(s, p);
    sp_program_set_texture(p, "u_position", 0, s->position[s->cur]);
    sp_draw_desc d = {0};
    d.primitive = SP_PRIMITIVE_POINTS;
    d.count = s->desc.particle_count;
    d.clear = 1;
    d.blend = SP_BLEND_ADD;
    sp_result r = sp__surface_draw(s, p, &s->occupancy, 1, &d);
    sp_program_set_texture(p, "u_position", 0, NULL);
    if (r != SP_OK) return sp__fail(r, "occupancy pass: %s", sp_last_error());
    s->stats.passes++;
    sp__occupancy_uniforms(s, constraint);
    float rate = (float)s->probe.probes_per_step / (float)s->desc.particle_count;
    sp_program_set_float(constraint, "u_probe_rate", 1, &rate);
    sp_program_set_float(constraint, "u_probe_accept", 1, &s->probe.accept_below);
    float alive = s->alive_pending ? (float)s->probe.alive : -1.0f;
    sp_program_set_float(constraint, "u_adapt", 1, &s->probe.adapt_rate);
    sp_program_set_float(constraint, "u_death_sigma", 1, &s->probe.death_sigma);
    sp_program_set_float(constraint, "u_fission_sigma", 1, &s->probe.fission_sigma);
    sp_program_set_float(constraint, "u_alive_init", 1, &alive);
    s->alive_pending = 0;
    sp_program_set_texture(constraint, "u_occupancy", 6, s->occupancy);
    return SP_OK;
}

sp_result sp_surface_set_probe(sp_surface *s, const sp_probe_desc *desc)
{
    SP_CHECK_PTR(s);
    sp_probe_desc d = {0};
    if (desc) d = *desc;
    int n = s->desc.particle_count;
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
    SP_TRY(sp__bind(s->ctx));
    sp_probe_desc old = s->probe;
    /* on before and after with the same program and table (sizes that follow
     * a moving surface change the cell only): uniforms, no rebuild */
    s->alive_pending = d.adapt_rate > 0.0f && d.alive > 0;
    if (old.probes_per_step > 0 && d.probes_per_step > 0 && old.newton_steps == d.newton_steps &&
        old.hash_size == d.hash_size) {
        s->probe = d;
        return SP_OK;
    }
    s->probe = d;
    if (s->have_hash) {
        sp_result r = sp__check_loop_budget(s, &s->approx, s->max_bucket);
        if (r != SP_OK) {
            s->probe = old;
            return r;
        }
    }
    sp_result r = sp__rebuild_constraint(s);
    if (r != SP_OK) {
        s->probe = old;
        return r;
    }
    sp__probe_release(s);
    if (d.probes_per_step == 0) return SP_OK;
    int max_tex = s->ctx->info.max_texture_size;
    int w = 1;
    while ((long long)w * w < d.hash_size) ++w;
    if (w > max_tex) w = max_tex;
    s->occ_width = w;
    s->occ_height = (d.hash_size + w - 1) / w;
    if (s->occ_height > max_tex) {
        s->probe = old;
        return sp__fail(SP_ERR_LIMIT, "probe.hash_size = %d: needs %d x %d texels, beyond GL_MAX_TEXTURE_SIZE %d",
                        d.hash_size, w, s->occ_height, max_tex);
    }
    r = sp_texture_create(s->ctx, s->occ_width, s->occ_height, SP_FORMAT_RGBA16F, &s->occupancy);
    if (r == SP_OK) r = sp_program_create(s->ctx, "occupancy.vert", "occupancy.frag", "", &s->occupancy_pass);
    if (r == SP_OK) s->stats.program_builds++;
    if (r != SP_OK) {
        char msg[2048];
        snprintf(msg, sizeof msg, "%s", sp_last_error());
        sp__probe_release(s);
        s->probe.probes_per_step = 0;
        sp__rebuild_constraint(s);
        return sp__fail(r, "%s", msg);
    }
    return SP_OK;
}

sp_result sp_surface_get_probe(sp_surface *s, sp_probe_desc *out)
{
    SP_CHECK_PTR(s);
    SP_CHECK_PTR(out);
    *out = s->probe;
    return SP_OK;
}

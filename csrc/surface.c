/* surface.c - surface particles in RGBA32F textures (3.3.1, 3.4.1, 3.5):
 * creation, seeding, the hash upload (3.6.3) and the constraint pass
 * (glsl/constraint.frag, Eq 36-38) over ping-pong position textures.
 *
 * Per step the CPU sets a handful of uniforms and issues one draw; no
 * particle data crosses the bus unless sp_surface_read is called. */
#include "surface_internal.h"
#include "compute.h"
#include "approx_internal.h"

#include <float.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void sp_surface_desc_defaults(sp_surface_desc *d)
{
    if (!d) return;
    if (d->particle_count == 0) d->particle_count = 65536;
    if (d->radius == 0) d->radius = 3.0f;
    if (d->scale == 0) d->scale = (float)(1.0 / sp__kernel_w0(d->kernel, d->radius)); /* c = 1 / W(0, h) */
    if (d->threshold == 0) d->threshold = 0.05f;
    if (d->feedback == 0 && !(d->zero_is_value & SP_SURFACE_ZERO_FEEDBACK)) d->feedback = 8.0f;
    if (d->dt == 0) d->dt = 0.05f;
    if (d->max_step == 0) d->max_step = 0.5f;
    if (d->eps_grad == 0) d->eps_grad = 1e-6f;
    if (d->seed == 0) d->seed = 1;
    if (d->trap_steps == 0) d->trap_steps = 40;
    if (d->trap_residual == 0) d->trap_residual = 0.01f;
}

static sp_result sp__validate(const sp_surface_desc *d, int max_tex)
{
    /* The table's bounds keep Eq 36 finite in float (tests/hard_cases): h^9
     * in W_poly6 underflows below h ~ 6e-5; the peak of a lone atom's F,
     * c W(0, h), and so |F^x|^2 must stay far from FLT_MAX. */
    SP_TRY(sp__params_check("sp_surface_desc", d));
    long long cap = (long long)max_tex * max_tex;
    if (cap > SP_FLOAT_EXACT_INT) cap = SP_FLOAT_EXACT_INT - 1;
    if (d->particle_count > cap)
        return sp__fail(SP_ERR_LIMIT,
                        "particle_count = %d: must be in [1, %lld] (float-exact indices, GL_MAX_TEXTURE_SIZE^2)",
                        d->particle_count, cap);
    {
        double peak = (double)d->scale * sp__kernel_w0(d->kernel, d->radius);
        if (!(peak >= 1e-6 && peak <= 1e6))
            return sp__fail(SP_ERR_OUT_OF_RANGE,
                            "scale = %g: c W(0, h) (a lone atom's peak F) = %g must be in [1e-6, 1e6]",
                            (double)d->scale, peak);
    }
    if (d->feedback * d->dt >= 2.0f)
        return sp__fail(SP_ERR_OUT_OF_RANGE,
                        "feedback = %g: must be >= 0 with feedback * dt < 2 (Euler stability of Eq 33), dt = %g",
                        (double)d->feedback, (double)d->dt);
    if (d->kernel != SP_KERNEL_POLY6 && d->kernel != SP_KERNEL_SPIKY)
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "kernel = %d: must be 0 (poly6) or 1 (spiky)", d->kernel);
    if (d->format != SP_FORMAT_RGBA32F && d->format != SP_FORMAT_RGBA16F)
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "format = %d: must be 0 (RGBA32F) or 1 (RGBA16F)", d->format);
    if (d->hash_function != SP_HASH_FUNCTION_FLOAT && d->hash_function != SP_HASH_FUNCTION_UINT32)
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "hash_function = %d: must be 0 (FLOAT) or 1 (UINT32)",
                        d->hash_function);
    if (d->atoms_at_rest != 0 && d->atoms_at_rest != 1)
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "atoms_at_rest = %d: must be 0 (Eq 36) or 1 (atoms at rest)",
                        d->atoms_at_rest);
    if (d->hash_method < SP_HASH_A || d->hash_method > SP_HASH_B)
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "hash_method = %d: must be 0 (A), 1 (A culled) or 2 (B)",
                        d->hash_method);
    return SP_OK;
}

sp_result sp__surface_staging(sp_surface *s, size_t floats)
{
    if (s->staging_floats >= floats) return SP_OK;
    float *b = realloc(s->staging, floats * sizeof *b);
    if (!b) return sp__fail(SP_ERR_OUT_OF_MEMORY, "staging buffer of %zu floats", floats);
    s->staging = b;
    s->staging_floats = floats;
    return SP_OK;
}

sp_result sp__surface_draw(sp_surface *s, sp_program *p, sp_texture **t, int n, const sp_draw_desc *d)
{
    s->stats.draw_calls++;
    return sp_draw(s->ctx, p, t, n, d);
}

/* The defines of the constraint program; SP_APPROX* lines only
 * when an approximation or the lookup count is on, so the default program
 * is the one built before. */
static void sp__constraint_defines(const sp_surface *s, char *defines, size_t size)
{
    int n = snprintf(defines, size,
                     "#define SP_HASH_METHOD %d\n#define SP_COLLISION_FILTER %d\n#define SP_SURFACE_KERNEL %d\n"
                     "#define SP_HASH_FUNCTION %d\n",
                     s->desc.hash_method, s->desc.no_collision_filter ? 0 : 1, s->desc.kernel,
                     s->desc.hash_function);
    const sp_approx_desc *a = &s->approx;
    if ((a->mode != SP_APPROX_EXACT || a->count_lookups) && n > 0 && (size_t)n < size)
        snprintf(defines + n, size - (size_t)n,
                 "#define SP_APPROX %d\n#define SP_MP_ORDER %d\n#define SP_MP_FALLBACK %d\n"
                 "#define SP_AMA_KERNEL %d\n#define SP_AMA_FIXED_GRADIENT %d\n#define SP_COUNT_LOOKUPS %d\n",
                 a->mode, a->order, a->no_fallback ? 0 : 1, a->ama_kernel, a->fixed_atom_gradient,
                 a->count_lookups);
    sp__probe_defines(&s->probe.desc, defines, size);
}

static sp_result sp__build_programs(sp_surface *s)
{
    char defines[512];
    sp__constraint_defines(s, defines, sizeof defines);
    SP_TRY(sp_program_create(s->ctx, "fullscreen.vert", "constraint.frag", defines, &s->constraint));
    s->stats.program_builds += 1;
    return SP_OK;
}

/* The sprite program of the point-sprite render (render.c), compiled on
 * the first render: a run that never renders (a benchmark's frames, a
 * measure) compiles nothing for it. */
sp_result sp__surface_sprite_program(sp_surface *s, sp_program **out)
{
    if (!s->sprite) {
        char defines[512];
        sp__constraint_defines(s, defines, sizeof defines);
        SP_TRY(sp_program_create(s->ctx, "sprite.vert", "sprite.frag", defines, &s->sprite));
        s->stats.program_builds += 1;
    }
    *out = s->sprite;
    return SP_OK;
}

sp_result sp_surface_create(sp_context *ctx, const sp_surface_desc *desc, sp_surface **out)
{
    SP_CHECK_PTR(out);
    *out = NULL;
    SP_TRY(sp__bind(ctx));
    sp_surface_desc d = {0};
    if (desc) d = *desc;
    sp_surface_desc_defaults(&d);
    SP_TRY(sp__validate(&d, ctx->info.max_texture_size));
    sp_surface *s = calloc(1, sizeof *s);
    if (!s) return sp__fail(SP_ERR_OUT_OF_MEMORY, "sp_surface_create: out of memory");
    s->ctx = ctx;
    s->desc = d;
    /* A near-square layout: width ceil(sqrt(n)), so 65536 particles are 256 x 256. */
    int w = (int)ceil(sqrt((double)d.particle_count));
    if (w > ctx->info.max_texture_size) w = ctx->info.max_texture_size;
    s->width = w;
    s->height = (d.particle_count + w - 1) / w;
    s->stats.state_width = s->width;
    s->stats.state_height = s->height;
    sp_result r = SP_OK;
    for (int i = 0; i < 2 && r == SP_OK; ++i) r = sp_texture_create(ctx, s->width, s->height, d.format, &s->position[i]);
    if (r == SP_OK) r = sp_texture_create(ctx, s->width, s->height, d.format, &s->velocity);
    if (r == SP_OK) r = sp_texture_create(ctx, s->width, s->height, d.format, &s->normal);
    if (r == SP_OK) r = sp_texture_create(ctx, s->width, s->height, d.format, &s->repulsion);
    if (r == SP_OK) r = sp__build_programs(s);
    const float zero[4] = {0, 0, 0, 0};
    if (r == SP_OK) r = sp_texture_clear(s->position[0], zero);
    if (r == SP_OK) r = sp_texture_clear(s->position[1], zero);
    if (r == SP_OK) r = sp_texture_clear(s->velocity, zero);
    if (r == SP_OK) r = sp_texture_clear(s->normal, zero);
    if (r == SP_OK) r = sp_texture_clear(s->repulsion, zero);
    if (r != SP_OK) {
        char msg[2048];
        snprintf(msg, sizeof msg, "%s", sp_last_error());
        sp_surface_destroy(s);
        return sp__fail(r, "%s", msg);
    }
    *out = s;
    return SP_OK;
}

void sp_surface_destroy(sp_surface *s)
{
    if (!s) return;
    sp_texture_destroy(s->position[0]);
    sp_texture_destroy(s->position[1]);
    sp_texture_destroy(s->velocity);
    sp_texture_destroy(s->normal);
    sp_texture_destroy(s->repulsion);
    sp_texture_destroy(s->table);
    sp_texture_destroy(s->pool_pos);
    sp_texture_destroy(s->pool_vel);
    sp_texture_destroy(s->records);
    sp__probe_release(&s->probe);
    sp__render_compute_destroy(s);
    sp__vertex_order_destroy(s);
    sp_program_destroy(s->constraint);
    sp_program_destroy(s->sprite);
    free(s->staging);
    free(s);
}

sp_result sp_surface_get_desc(sp_surface *s, sp_surface_desc *out)
{
    SP_CHECK_PTR(s);
    SP_CHECK_PTR(out);
    *out = s->desc;
    return SP_OK;
}

/* (Re)creates `*tex` at w x h if its size differs, then uploads `data`. */
static sp_result sp__upload_sized(sp_surface *s, sp_texture **tex, int w, int h, const float *data)
{
    if (*tex && ((*tex)->width != w || (*tex)->height != h)) {
        sp_texture_destroy(*tex);
        *tex = NULL;
    }
    if (!*tex) SP_TRY(sp_texture_create(s->ctx, w, h, SP_FORMAT_RGBA32F, tex));
    size_t n = (size_t)w * (size_t)h * 4u;
    SP_TRY(sp_texture_upload(*tex, data, n));
    s->stats.bytes_uploaded += (int64_t)(n * sizeof(float));
    return SP_OK;
}

/* The hash's table and pools (finite by sp_hash_build's checks) into
 * textures that only grow: a sequence's pools change height with every
 * frame's element count, so a texture is made 1/8 taller than asked for
 * and only the rows in use are uploaded. The lookups address texels
 * through the texture's own size (u_pool_size) and read only within the
 * table's (offset, count), so rows past the pool's are never read. */
static sp_result sp__upload_hash_array(sp_surface *s, sp_texture **tex, int w, int h, const float *data)
{
    if (*tex && ((*tex)->width != w || (*tex)->height < h)) {
        sp_texture_destroy(*tex);
        *tex = NULL;
    }
    if (!*tex) {
        /* the slack stops at the GL limit; a pool past the limit itself fails in sp_texture_create */
        int limit = s->ctx->info.max_texture_size > 0 ? s->ctx->info.max_texture_size : h;
        int rows = h + h / 8 < limit ? h + h / 8 : limit;
        SP_TRY(sp_texture_create(s->ctx, w, rows > h ? rows : h, SP_FORMAT_RGBA32F, tex));
    }
    SP_TRY(sp__texture_upload_rows(*tex, h, data));
    s->stats.bytes_uploaded += (int64_t)w * h * 4 * (int64_t)sizeof(float);
    return SP_OK;
}

/* HARD_CASES BUG-LOOP-LIMIT: a renderer with a loop budget (gallivm: 65535
 * iterations per invocation, all loops together, silently cut) would sum
 * a long bucket in part. A particle walks at most 8 buckets (method B's
 * corners; the approximations add a record search per bucket, at most as
 * long), and a SIMD group runs each loop as long as its longest lane, so
 * corners x walks x the largest bucket + a margin for the fixed loops
 * bounds what one invocation can need. Refuse beyond the budget. */
#define SP_LOOP_MARGIN 64
static sp_result sp__check_loop_budget(const sp_surface *s, const sp_approx_desc *approx, int64_t largest)
{
    int budget = s->ctx->info.loop_budget;
    if (budget <= 0) return SP_OK;
    int64_t corners = s->desc.hash_method == SP_HASH_B ? 8 : 1;
    int64_t walks = approx->mode != SP_APPROX_EXACT ? 2 : 1;
    /* a probe evaluates F at newton_steps + 1 more points (adapt.c) */
    int64_t probe = sp__probe_walks(&s->probe.desc);
    walks *= probe;
    int64_t need = corners * walks * largest + SP_LOOP_MARGIN;
    if (need <= budget) return SP_OK;
    int64_t most = (budget - SP_LOOP_MARGIN) / (corners * walks);
    return sp__fail(SP_ERR_LIMIT,
                    "max_bucket_elements = %lld: a particle's lookups (hash method %d: %lld bucket(s)%s) can "
                    "need %lld loop iterations, but the renderer (%s) ends one shader invocation's loops "
                    "after %d in all, so F would be summed in part; spread the atoms over more cells "
                    "(a smaller cell_size) or buckets (a larger hash_size): at most %lld elements per bucket",
                    (long long)largest, s->desc.hash_method, (long long)corners,
                    walks > probe ? ", each walked twice by the approximation" :
                    probe > 1 ? ", walked again at each probe step" : "", (long long)need,
                    s->ctx->info.gl_renderer, budget, (long long)most);
}

sp_result sp_surface_set_hash(sp_surface *s, sp_hash *hash)
{
    SP_CHECK_PTR(s);
    SP_CHECK_PTR(hash);
    SP_TRY(sp__bind(s->ctx));
    double t0 = sp__now_ms();
    sp_hash_stats st;
    SP_TRY(sp_hash_get_stats(hash, &st));
    sp_hash_desc hd;
    SP_TRY(sp__hash_desc(hash, &hd));
    if (hd.method != s->desc.hash_method)
        return sp__fail(SP_ERR_INVALID_ARGUMENT,
                        "hash method = %d, but the surface was created for hash_method = %d (its shader is compiled for one)",
                        hd.method, s->desc.hash_method);
    if (hd.hash_function != s->desc.hash_function)
        return sp__fail(SP_ERR_INVALID_ARGUMENT,
                        "hash hash_function = %d, but the surface was created for hash_function = %d (its shader "
                        "computes Eq 53 one way)", hd.hash_function, s->desc.hash_function);
    /* Method A adds an atom to the cells within the hash's radius of it,
     * method B queries the cells within that radius of the particle: a hash
     * built for a smaller radius than the surface's h silently drops the
     * atoms between the two from F (Eq 43). */
    if (hd.radius < s->desc.radius)
        return sp__fail(SP_ERR_INVALID_ARGUMENT,
                        "hash radius = %.9g is smaller than the surface radius = %.9g: the hash %s only the "
                        "cells within %.9g of %s, so F (Eq 43) would miss the atoms between %.9g and %.9g; "
                        "build the hash with radius >= %.9g",
                        (double)hd.radius, (double)s->desc.radius,
                        hd.method == SP_HASH_B ? "queries" : "adds an atom to", (double)hd.radius,
                        hd.method == SP_HASH_B ? "a particle" : "it", (double)hd.radius,
                        (double)s->desc.radius, (double)s->desc.radius);
    SP_TRY(sp__check_loop_budget(s, &s->approx, st.max_bucket_elements));
    size_t tn = (size_t)st.table_width * st.table_height * 4u;
    /* an approximation needs the hash's cell records */
    const sp__cells *cells = NULL;
    if (s->approx.mode == SP_APPROX_AMA || s->approx.mode == SP_APPROX_MULTIPOLE) {
        cells = sp__hash_cells(hash);
        if (!cells)
            return sp__fail(SP_ERR_STATE, "approx mode = %d needs the hash's cell records: sp_hash_set_cells "
                                          "(enabled = 1) before sp_hash_build", s->approx.mode);
        if (s->approx.mode == SP_APPROX_AMA && cells->stats.merge_buckets)
            return sp__fail(SP_ERR_STATE, "approx mode = 1 (AMA) needs one record per grid cell: the hash's "
                                          "records merge buckets (merge_buckets = 1)");
    }
    /* the hash's own arrays are uploaded as they are; only the records'
     * table (z, w) needs a staged copy */
    const float *table, *ppos, *pvel;
    SP_TRY(sp__hash_arrays(hash, &table, &ppos, &pvel));
    if (cells) { /* the table's z, w: (first record, records) of each bucket */
        SP_TRY(sp__surface_staging(s, tn));
        float *t = s->staging;
        memcpy(t, table, tn * sizeof(float));
        for (size_t i = 0; i < tn; i += 4) {
            t[i + 2] = cells->table[i];
            t[i + 3] = cells->table[i + 1];
        }
        table = t;
    }
    SP_TRY(sp__upload_hash_array(s, &s->table, st.table_width, st.table_height, table));
    SP_TRY(sp__upload_hash_array(s, &s->pool_pos, st.pool_width, st.pool_height, ppos));
    SP_TRY(sp__upload_hash_array(s, &s->pool_vel, st.pool_width, st.pool_height, pvel));
    s->cells_uploaded = 0;
    if (cells) {
        const sp_hash_cells_stats *cs = &cells->stats;
        SP_TRY(sp__upload_sized(s, &s->records, cs->record_width, cs->record_height, cells->records));
        s->sphere_radius = cs->sphere_radius;
        s->cells_merged = (float)cs->merge_buckets;
        s->cell_volume = hd.cell_size * hd.cell_size * hd.cell_size;
        s->cells_uploaded = 1;
    }
    s->cell_size = hd.cell_size;
    s->offset = hd.offset;
    s->hash_size = (float)hd.hash_size;
    s->query_radius = hd.radius;
    s->pool_count = (float)st.added_elements;
    s->max_bucket = st.max_bucket_elements;
    s->have_hash = 1;
    s->stats.hash_uploads++;
    if (s->desc.timing) s->ctx->gl.Finish();
    s->stats.upload_ms += sp__now_ms() - t0;
    return SP_OK;
}

static double sp__uniform01(uint32_t *state) { return (sp__xorshift32(state) >> 8) * (1.0 / 16777216.0); }

sp_result sp_surface_seed(sp_surface *s, const float *atoms, int atom_count, uint32_t seed)
{
    SP_CHECK_PTR(s);
    SP_CHECK_PTR(atoms);
    if (atom_count < 1) return sp__fail(SP_ERR_OUT_OF_RANGE, "atom_count = %d: must be >= 1", atom_count);
    for (int i = 0; i < atom_count; ++i)
        if (!sp__all_finite(atoms + 3 * (size_t)i, 3))
            return sp__fail(SP_ERR_INVALID_ARGUMENT, "atom_positions[%d] is not finite", i);
    size_t n = (size_t)s->width * s->height * 4u;
    SP_TRY(sp__surface_staging(s, n));
    float *buf = s->staging;
    memset(buf, 0, n * sizeof *buf);
    uint32_t st = seed ? seed : 0x9E3779B9u;
    for (int k = 0; k < 8; ++k) sp__xorshift32(&st);
    double h = s->desc.radius * 0.999; /* strictly inside: F > 0 at every seed */
    for (int i = 0; i < s->desc.particle_count; ++i) {
        int a = (int)(sp__uniform01(&st) * atom_count);
        if (a >= atom_count) a = atom_count - 1;
        double x, y, z, r2;
        do { /* uniform in the unit ball by rejection */
            x = 2.0 * sp__uniform01(&st) - 1.0;
            y = 2.0 * sp__uniform01(&st) - 1.0;
            z = 2.0 * sp__uniform01(&st) - 1.0;
            r2 = x * x + y * y + z * z;
        } while (r2 > 1.0);
        buf[4 * i + 0] = (float)(atoms[3 * a + 0] + h * x);
        buf[4 * i + 1] = (float)(atoms[3 * a + 1] + h * y);
        buf[4 * i + 2] = (float)(atoms[3 * a + 2] + h * z);
    }
    SP_TRY(sp_texture_upload(s->position[s->cur], buf, n));
    memset(buf, 0, n * sizeof *buf);
    SP_TRY(sp_texture_upload(s->repulsion, buf, n));
    s->stats.bytes_uploaded += (int64_t)(2 * n * sizeof(float));
    sp__vertex_order_seeded(s);
    return SP_OK;
}

void sp__set_hash_uniforms(sp_surface *s, sp_program *p)
{
    float v2[2];
    v2[0] = (float)s->table->width;
    v2[1] = (float)s->table->height;
    sp_program_set_float(p, "u_table_size", 2, v2);
    v2[0] = (float)s->pool_pos->width;
    v2[1] = (float)s->pool_pos->height;
    sp_program_set_float(p, "u_pool_size", 2, v2);
    sp_program_set_float(p, "u_cell", 1, &s->cell_size);
    sp_program_set_float(p, "u_offset", 1, &s->offset);
    sp_program_set_float(p, "u_hash_size", 1, &s->hash_size);
    sp_program_set_float(p, "u_query_radius", 1, &s->query_radius);
    sp_program_set_texture(p, "u_table", 2, s->table);
    sp_program_set_texture(p, "u_atom_pos", 3, s->pool_pos);
    sp_program_set_texture(p, "u_atom_vel", 4, s->pool_vel);
}

/* the uniforms of ama.glsl, multipole.glsl and cell_records.glsl */
static void sp__set_approx_uniforms(sp_surface *s, sp_program *p)
{
    const sp_approx_desc *a = &s->approx;
    float mind = a->min_distance > 0.0f ? a->min_distance : 1e-3f * s->desc.radius;
    sp_program_set_float(p, "u_min_distance", 1, &mind);
    if (!s->cells_uploaded) return;
    float v2[2] = {(float)s->records->width, (float)s->records->height};
    sp_program_set_float(p, "u_records_size", 2, v2);
    sp_program_set_float(p, "u_cells_merged", 1, &s->cells_merged);
    sp_program_set_float(p, "u_sphere_radius", 1, &s->sphere_radius);
    sp_program_set_float(p, "u_cell_volume", 1, &s->cell_volume);
    sp_program_set_texture(p, "u_records", 5, s->records);
}

static sp_result sp__rebuild_constraint(sp_surface *s)
{
    char defines[512];
    sp__constraint_defines(s, defines, sizeof defines);
    sp_program *p = NULL;
    SP_TRY(sp_program_create(s->ctx, "fullscreen.vert", "constraint.frag", defines, &p));
    sp_program_destroy(s->constraint);
    s->constraint = p;
    s->stats.program_builds++;
    return SP_OK;
}

sp_result sp_surface_set_approx(sp_surface *s, const sp_approx_desc *desc)
{
    SP_CHECK_PTR(s);
    sp_approx_desc a = {0};
    if (desc) a = *desc;
    if (a.mode < SP_APPROX_EXACT || a.mode > SP_APPROX_INVERSE_EXACT)
        return sp__fail(SP_ERR_INVALID_ARGUMENT,
                        "approx.mode = %d: must be 0 (exact), 1 (AMA), 2 (multipole) or 3 (inverse exact)", a.mode);
    if (a.mode != SP_APPROX_EXACT && s->desc.hash_method != SP_HASH_B)
        return sp__fail(SP_ERR_INVALID_ARGUMENT,
                        "approx.mode = %d needs hash_method = 2 (B: own cell and neighbour cells, 3.8.1); "
                        "hash_method = %d", a.mode, s->desc.hash_method);
    if (a.order < 0 || a.order > 2)
        return sp__fail(SP_ERR_OUT_OF_RANGE, "approx.order = %d: must be 0, 1 or 2 (monopole .. quadrupole)",
                        a.order);
    if (a.ama_kernel != 0 && a.ama_kernel != 1)
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "approx.ama_kernel = %d: must be 0 (centroid) or 1 (lens average)",
                        a.ama_kernel);
    if ((a.no_fallback != 0 && a.no_fallback != 1) || (a.fixed_atom_gradient != 0 && a.fixed_atom_gradient != 1) ||
        (a.count_lookups != 0 && a.count_lookups != 1))
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "approx.no_fallback, fixed_atom_gradient, count_lookups: must be 0 or 1");
    if (!isfinite(a.min_distance) || a.min_distance < 0.0f)
        return sp__fail(SP_ERR_OUT_OF_RANGE, "approx.min_distance = %g: must be finite and >= 0 (0: 1e-3 radius)",
                        (double)a.min_distance);
    SP_TRY(sp__bind(s->ctx));
    if (s->have_hash) SP_TRY(sp__check_loop_budget(s, &a, s->max_bucket));
    sp_approx_desc old = s->approx;
    s->approx = a;
    sp_result r = sp__rebuild_constraint(s);
    if (r != SP_OK) {
        s->approx = old;
        return r;
    }
    /* records uploaded for one mode serve the other, except merged ones for the AMA */
    if (a.mode == SP_APPROX_AMA && s->cells_merged > 0.5f) s->cells_uploaded = 0;
    return SP_OK;
}

sp_result sp_surface_get_approx(sp_surface *s, sp_approx_desc *out)
{
    SP_CHECK_PTR(s);
    SP_CHECK_PTR(out);
    *out = s->approx;
    return SP_OK;
}

/* The probes of csrc/adapt.c: validated there, the constraint program
 * (its SP_PROBE defines) and the loop budget here. */
sp_result sp_surface_set_probe(sp_surface *s, const sp_probe_desc *desc)
{
    SP_CHECK_PTR(s);
    sp_probe_desc d;
    SP_TRY(sp__probe_resolve(desc, s->desc.particle_count, &d));
    SP_TRY(sp__bind(s->ctx));
    sp_probe_desc old = s->probe.desc;
    s->probe.alive_pending = d.adapt_rate > 0.0f && d.alive > 0;
    /* on before and after with the same program and table (sizes that follow
     * a moving surface change the cell only): uniforms, no rebuild */
    s->probe.desc = d;
    if (sp__probe_same_program(&old, &d)) return SP_OK;
    sp_result r = s->have_hash ? sp__check_loop_budget(s, &s->approx, s->max_bucket) : SP_OK;
    if (r == SP_OK) r = sp__rebuild_constraint(s);
    if (r != SP_OK) {
        s->probe.desc = old;
        return r;
    }
    r = sp__probe_allocate(&s->probe, s->ctx, &s->stats);
    if (r != SP_OK) {
        char msg[2048];
        snprintf(msg, sizeof msg, "%s", sp_last_error());
        s->probe.desc.probes_per_step = 0;
        sp__rebuild_constraint(s);
        return sp__fail(r, "%s", msg);
    }
    return SP_OK;
}

sp_result sp_surface_get_probe(sp_surface *s, sp_probe_desc *out)
{
    SP_CHECK_PTR(s);
    SP_CHECK_PTR(out);
    *out = s->probe.desc;
    return SP_OK;
}

void sp__surface_state_uniforms(sp_surface *s, sp_program *p)
{
    float v2[2] = {(float)s->width, (float)s->height};
    float count = (float)s->desc.particle_count;
    sp_program_set_float(p, "u_state_size", 2, v2);
    sp_program_set_float(p, "u_count", 1, &count);
}

sp_result sp_surface_step(sp_surface *s, int steps)
{
    SP_CHECK_PTR(s);
    if (steps < 0) return sp__fail(SP_ERR_OUT_OF_RANGE, "steps = %d: must be >= 0", steps);
    if (!s->have_hash) return sp__fail(SP_ERR_STATE, "sp_surface_step: no hash uploaded (call sp_surface_set_hash first)");
    SP_TRY(sp__bind(s->ctx));
    double t0 = sp__now_ms();
    sp_program *p = s->constraint;
    const sp_surface_desc *d = &s->desc;
    sp__surface_state_uniforms(s, p);
    sp__set_hash_uniforms(s, p);
    if (s->approx.mode != SP_APPROX_EXACT || s->approx.count_lookups) {
        if ((s->approx.mode == SP_APPROX_AMA || s->approx.mode == SP_APPROX_MULTIPOLE) && !s->cells_uploaded)
            return sp__fail(SP_ERR_STATE, "sp_surface_step: approx mode = %d has no cell records uploaded "
                                          "(sp_surface_set_hash after sp_surface_set_approx)", s->approx.mode);
        sp__set_approx_uniforms(s, p);
    }
    /* |F^x| below eps_grad c W(0, h) / h is degenerate (N-REF-3): the scale
     * of a lone atom's gradient, in double so the square cannot underflow */
    double eps = (double)d->eps_grad * d->scale * sp__kernel_w0(d->kernel, d->radius) / d->radius;
    float eps2 = (float)fmax(eps * eps, (double)FLT_MIN);
    float use_env = d->no_environment ? 0.0f : 1.0f;
    sp_program_set_float(p, "u_radius", 1, &d->radius);
    sp_program_set_float(p, "u_scale", 1, &d->scale);
    sp_program_set_float(p, "u_threshold", 1, &d->threshold);
    sp_program_set_float(p, "u_feedback", 1, &d->feedback);
    sp_program_set_float(p, "u_dt", 1, &d->dt);
    sp_program_set_float(p, "u_max_step", 1, &d->max_step);
    sp_program_set_float(p, "u_eps_grad2", 1, &eps2);
    sp_program_set_float(p, "u_use_env", 1, &use_env);
    float motion = d->atoms_at_rest ? 0.0f : 1.0f;
    sp_program_set_float(p, "u_atom_motion", 1, &motion);
    sp_program_set_texture(p, "u_repulsion", 1, s->repulsion);
    float reseed = d->reseed_lost ? 1.0f : 0.0f, seed = (float)(d->seed % 65536u);
    sp_program_set_float(p, "u_reseed", 1, &reseed);
    sp_program_set_float(p, "u_seed", 1, &seed);
    sp_program_set_float(p, "u_pool_count", 1, &s->pool_count);
    float trap = (float)d->trap_steps;
    sp_program_set_float(p, "u_trap_steps", 1, &trap);
    sp_program_set_float(p, "u_trap_residual", 1, &d->trap_residual);
    sp_draw_desc dd = {0};
    dd.primitive = SP_PRIMITIVE_FULLSCREEN;
    const float state_size[2] = {(float)s->width, (float)s->height};
    for (int i = 0; i < steps; ++i) {
        sp_program_set_texture(p, "u_position", 0, s->position[s->cur]);
        sp_texture *targets[3] = {s->position[1 - s->cur], s->velocity, s->normal};
        /* The repulsion texture is sampled here and written only by the
         * distribution passes, never in this draw. */
        float step_no = (float)(s->stats.steps % 65536);
        sp_program_set_float(p, "u_step", 1, &step_no);
        SP_TRY(sp__probe_before_step(&s->probe, s->ctx, s->position[s->cur], state_size, d->particle_count, p,
                                     &s->stats));   /* nothing when the probes are off */
        sp_result r = sp__surface_draw(s, p, targets, 3, &dd);
        if (r != SP_OK) return sp__fail(r, "constraint pass: %s", sp_last_error());
        s->cur = 1 - s->cur;
        s->stats.steps++;
        s->stats.passes++;
        double reorder_ms;   /* the re-sort's time is the vertex order's, not the constraint's */
        SP_TRY(sp__vertex_order_after_step(s, &reorder_ms));
        t0 += reorder_ms;
    }
    sp_program_set_texture(p, "u_position", 0, NULL);
    if (d->timing) {
        s->ctx->gl.Finish();
        s->stats.constraint_ms += sp__now_ms() - t0;
    }
    return SP_OK;
}

static sp_result sp__read_first(sp_surface *s, sp_texture *t, float *out)
{
    size_t n = (size_t)s->width * s->height * 4u;
    SP_TRY(sp__surface_staging(s, n));
    SP_TRY(sp_texture_read(t, s->staging, n));
    memcpy(out, s->staging, (size_t)s->desc.particle_count * 4u * sizeof(float));
    s->stats.bytes_read_back += (int64_t)(n * sizeof(float));
    return SP_OK;
}

sp_result sp_surface_read(sp_surface *s, float *positions, float *velocities, float *normals,
                          float *repulsion)
{
    SP_CHECK_PTR(s);
    if (positions) SP_TRY(sp__read_first(s, s->position[s->cur], positions));
    if (velocities) SP_TRY(sp__read_first(s, s->velocity, velocities));
    if (normals) SP_TRY(sp__read_first(s, s->normal, normals));
    if (repulsion) SP_TRY(sp__read_first(s, s->repulsion, repulsion));
    return SP_OK;
}

static sp_result sp__write_first(sp_surface *s, sp_texture *t, const float *in, const char *what, int zero_w)
{
    size_t used = (size_t)s->desc.particle_count * 4u;
    size_t n = (size_t)s->width * s->height * 4u;
    for (size_t i = 0; i < used; ++i)
        if (!isfinite(in[i]) && !(zero_w && i % 4 == 3))
            return sp__fail(SP_ERR_INVALID_ARGUMENT, "%s: particle %zu, channel %zu is not finite", what,
                            i / 4, i % 4);
    SP_TRY(sp__surface_staging(s, n));
    memset(s->staging, 0, n * sizeof(float));
    memcpy(s->staging, in, used * sizeof(float));
    if (zero_w)
        for (size_t i = 3; i < used; i += 4) s->staging[i] = 0.0f;
    SP_TRY(sp_texture_upload(t, s->staging, n));
    s->stats.bytes_uploaded += (int64_t)(n * sizeof(float));
    return SP_OK;
}

sp_result sp_surface_write(sp_surface *s, const float *positions, const float *repulsion)
{
    SP_CHECK_PTR(s);
    if (positions) SP_TRY(sp__write_first(s, s->position[s->cur], positions, "positions", 1));
    if (repulsion) SP_TRY(sp__write_first(s, s->repulsion, repulsion, "repulsion", 0));
    return SP_OK;
}

sp_result sp_surface_get_stats(sp_surface *s, sp_surface_stats *out)
{
    SP_CHECK_PTR(s);
    SP_CHECK_PTR(out);
    *out = s->stats;
    return SP_OK;
}

sp_result sp_surface_reset_stats(sp_surface *s)
{
    SP_CHECK_PTR(s);
    int w = s->stats.state_width, h = s->stats.state_height;
    memset(&s->stats, 0, sizeof s->stats);
    s->stats.state_width = w;
    s->stats.state_height = h;
    return SP_OK;
}

sp_texture *sp_surface_texture(sp_surface *s, int which)
{
    if (!s) return NULL;
    switch (which) {
    case 0: return s->position[s->cur];
    case 1: return s->velocity;
    case 2: return s->normal;
    case 3: return s->repulsion;
    default: return NULL;
    }
}

/* pass2_bench.c - a benchmark prototype (sp_pass2_bench_*; docs/COMPUTE.md
 * "Pass 2 by compute"), outside the Shader Model 3.0 profile: pass 2 of
 * 3.6.4 (Eq 45-46, Figure 20) as a compute scatter with atomicAdd into
 * per-pixel sums (glsl/pass2_scatter.comp), beside the faithful scatter
 * pass (blended sprites) and the gather pass, to measure which is the
 * better modern pass 2. Not a pipeline option: nothing else calls it. */
#include "compute.h"
#include "neighbours_internal.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define SP_PASS2_MAX_CONTRIBUTORS 4096

typedef void(APIENTRYP sp__get_buffer_sub_data)(GLenum target, GLintptr offset, GLsizeiptr size, void *data);

struct sp_pass2_bench {
    sp_neighbours *n;
    sp_pass2_bench_desc desc;
    int float_available, float_atomics;
    sp__cs cs;
    sp__get_buffer_sub_data GetBufferSubData;
};

static int sp__has_ext(sp_context *ctx, const char *ext)
{
    GLint k = 0;
    ctx->gl.GetIntegerv(GL_NUM_EXTENSIONS, &k);
    for (GLint i = 0; i < k; ++i) {
        const char *e = (const char *)ctx->gl.GetStringi(GL_EXTENSIONS, (GLuint)i);
        if (e && !strcmp(e, ext)) return 1;
    }
    return 0;
}

sp_result sp_pass2_bench_create(sp_neighbours *n, const sp_pass2_bench_desc *desc, sp_pass2_bench **out)
{
    SP_CHECK_PTR(n);
    SP_CHECK_PTR(out);
    *out = NULL;
    sp_context *ctx = n->surface->ctx;
    SP_TRY(sp__bind(ctx));
    SP_TRY(sp__compute_require(ctx, "pass 2 by compute (benchmark)"));
    sp_pass2_bench_desc d = {0};
    if (desc) d = *desc;
    if (d.max_contributors == 0) d.max_contributors = SP_PASS2_MAX_CONTRIBUTORS;
    if (d.max_contributors < 1 || d.max_contributors > (1 << 24))
        return sp__fail(SP_ERR_OUT_OF_RANGE, "max_contributors = %d: must be in [1, 16777216]", d.max_contributors);
    sp_pass2_bench *b = calloc(1, sizeof *b);
    if (!b) return sp__fail(SP_ERR_OUT_OF_MEMORY, "pass 2 bench: out of memory");
    b->n = n;
    b->desc = d;
    b->float_available = sp__has_ext(ctx, "GL_NV_shader_atomic_float");
    b->float_atomics = b->float_available && !d.fixed_point;
    *(void **)&b->GetBufferSubData = ctx->backend->get_proc(ctx, "glGetBufferSubData");
    char defines[128];
    snprintf(defines, sizeof defines, "#define SP_FLOAT_ATOMICS %d\n#define SP_COUNT %d\n", b->float_atomics,
             d.count_contributions ? 1 : 0);
    int R = n->desc.resolution;
    sp_result r = sp__cs_create(ctx, "pass2_scatter.comp", defines, &b->cs);
    if (r == SP_OK) r = sp__cs_keys(&b->cs, 4 * R * R);
    if (r == SP_OK && !b->GetBufferSubData) r = sp__fail(SP_ERR_LIMIT, "glGetBufferSubData not found");
    if (r != SP_OK) {
        sp_pass2_bench_destroy(b);
        return r;
    }
    *out = b;
    return SP_OK;
}

void sp_pass2_bench_destroy(sp_pass2_bench *b)
{
    if (!b) return;
    sp__cs_release(&b->cs);
    free(b);
}

sp_result sp_pass2_bench_run(sp_pass2_bench *b, sp_texture *target, sp_pass2_bench_info *info)
{
    SP_CHECK_PTR(b);
    SP_CHECK_PTR(target);
    sp_neighbours *n = b->n;
    sp_surface *s = n->surface;
    sp_context *ctx = s->ctx;
    SP_TRY(sp__bind(ctx));
    int R = n->desc.resolution;
    if (R * R * 4 > b->cs.pixels)
        return sp__fail(SP_ERR_STATE, "pass 2 bench: the resolution changed to %d since it was made", R);
    if (target->width != R || target->height != R || target->format != SP_FORMAT_RGBA32F)
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "pass 2 bench: the target must be RGBA32F %d x %d (%d x %d given)",
                        R, R, target->width, target->height);
    if (n->stats.steps < 1)
        return sp__fail(SP_ERR_STATE, "pass 2 bench: no pass-1 image yet (sp_neighbours_step first)");
    float h = n->desc.radius, c = n->desc.strength;
    double pi = 3.14159265358979323846;
    double max_term = c * fmax(45.0 / (pi * pow(h, 4.0)), 15.0 / (pi * pow(h, 3.0)));
    double scale = 1.0;
    if (!b->float_atomics) {   /* the largest power of two with max_contributors x max_term x scale < 2^31 */
        double limit = 2147483647.0 / ((double)b->desc.max_contributors * max_term);
        scale = ldexp(1.0, (int)floor(log2(limit)));
    }
    float fscale = (float)scale;
    sp_gl *gl = &ctx->gl;
    sp__cs *cs = &b->cs;
    const int counts[3] = {4 * R * R, s->desc.particle_count, R * R};
    for (int k = 0; k < 3; ++k) {
        GLuint p = cs->stage[k];
        sp__cs_set_int2(cs, p, "u_state_size", s->width, s->height);
        sp__cs_set_int(cs, p, "u_count", counts[k]);
        sp__cs_set_mat4(cs, p, "u_ortho", n->ortho);
        sp__cs_set_int2(cs, p, "u_image_size", R, R);
        sp__cs_set_float(cs, p, "u_radius", 1, &h);
        sp__cs_set_float(cs, p, "u_strength", 1, &c);
        sp__cs_set_float(cs, p, "u_pixels_per_unit", 1, &n->pixels_per_unit);
        sp__cs_set_float(cs, p, "u_scale", 1, &fscale);
    }
    cs->gl.BindBufferBase(GL_SHADER_STORAGE_BUFFER, 0, cs->buffers[0]);
    cs->gl.BindBufferBase(GL_SHADER_STORAGE_BUFFER, 1, cs->buffers[1]);
    cs->gl.BindImageTexture(0, target->id, 0, GL_FALSE, 0, GL_WRITE_ONLY, GL_RGBA32F);
    gl->Finish();
    double t0 = sp__now_ms(), ms[3];
    for (int k = 0; k < 3; ++k) {
        gl->UseProgram(cs->stage[k]);
        sp__cs_set_texture(cs, cs->stage[k], "u_position", 0, s->position[s->cur]);
        sp__cs_set_texture(cs, cs->stage[k], "u_image", 1, n->image[0]);
        cs->gl.DispatchCompute((GLuint)(counts[k] + SP_CS_GROUP_1D - 1) / SP_CS_GROUP_1D, 1, 1);
        cs->gl.MemoryBarrier(GL_SHADER_STORAGE_BARRIER_BIT | GL_TEXTURE_FETCH_BARRIER_BIT |
                             GL_SHADER_IMAGE_ACCESS_BARRIER_BIT | GL_TEXTURE_UPDATE_BARRIER_BIT);
        gl->Finish();
        double t1 = sp__now_ms();
        ms[k] = t1 - t0;
        t0 = t1;
    }
    int most = -1;
    if (b->desc.count_contributions) {
        size_t px = (size_t)R * R;
        uint32_t *cnt = malloc(px * sizeof *cnt);
        if (!cnt) return sp__fail(SP_ERR_OUT_OF_MEMORY, "pass 2 bench: counts");
        gl->BindBuffer(GL_SHADER_STORAGE_BUFFER, cs->buffers[1]);
        b->GetBufferSubData(GL_SHADER_STORAGE_BUFFER, 0, (GLsizeiptr)(px * sizeof *cnt), cnt);
        gl->BindBuffer(GL_SHADER_STORAGE_BUFFER, 0);
        most = 0;
        for (size_t i = 0; i < px; ++i)
            if ((int)cnt[i] > most) most = (int)cnt[i];
        free(cnt);
    }
    sp__cs_unbind(cs, GL_RGBA32F, 2, 2, 2);
    if (info) {
        memset(info, 0, sizeof *info);
        info->float_atomics_available = b->float_available;
        info->float_atomics = b->float_atomics;
        info->scale = b->float_atomics ? 0.0 : scale;
        info->max_term = max_term;
        info->max_contributors = b->desc.max_contributors;
        info->most_contributions = most;
        for (int k = 0; k < 3; ++k) {
            info->stage_ms[k] = ms[k];
            info->ms += ms[k];
        }
    }
    return sp__gl_check(ctx, "pass 2 bench");
}

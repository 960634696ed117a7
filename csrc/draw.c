/* draw.c - GPGPU by rendering: one draw call into 1..n float targets through
 * the context's framebuffer object (multiple render targets, as Shader
 * Model 3.0 allowed), optional additive blending (3.6.4 accumulates the
 * repulsion forces and densities this way) and an optional depth test
 * (3.6.4 pass 1 keeps the front-most particle per pixel). */
#include "gl.h"

#include <stdlib.h>

static const char *sp__fb_status_name(GLenum s)
{
    switch (s) {
    case GL_FRAMEBUFFER_INCOMPLETE_ATTACHMENT: return "GL_FRAMEBUFFER_INCOMPLETE_ATTACHMENT";
    case GL_FRAMEBUFFER_INCOMPLETE_MISSING_ATTACHMENT: return "GL_FRAMEBUFFER_INCOMPLETE_MISSING_ATTACHMENT";
    case GL_FRAMEBUFFER_UNSUPPORTED: return "GL_FRAMEBUFFER_UNSUPPORTED";
    case GL_FRAMEBUFFER_INCOMPLETE_MULTISAMPLE: return "GL_FRAMEBUFFER_INCOMPLETE_MULTISAMPLE";
    default: return "incomplete framebuffer";
    }
}

/* The point index attribute holds 0, 1, ..., n - 1 as floats (exact below
 * 2^24, the particle limit): grown when a larger count is drawn, doubling,
 * so a frame loop never refills it. */
static sp_result sp__index_buffer(sp_context *ctx, int count)
{
    if (count <= ctx->index_capacity) return SP_OK;
    long long cap = (long long)ctx->index_capacity * 2;
    if (cap < count) cap = count;
    if (cap > SP_FLOAT_EXACT_INT) cap = SP_FLOAT_EXACT_INT;
    float *idx = malloc((size_t)cap * sizeof *idx);
    if (!idx) return sp__fail(SP_ERR_OUT_OF_MEMORY, "point index buffer of %lld floats", cap);
    for (long long i = 0; i < cap; ++i) idx[i] = (float)i;
    sp_gl *gl = &ctx->gl;
    gl->BindBuffer(GL_ARRAY_BUFFER, ctx->index_vbo);
    gl->BufferData(GL_ARRAY_BUFFER, (GLsizeiptr)(cap * (long long)sizeof *idx), idx, GL_STATIC_DRAW);
    free(idx);
    gl->BindVertexArray(ctx->vao);
    gl->VertexAttribPointer(SP_ATTRIB_INDEX, 1, GL_FLOAT, GL_FALSE, 0, NULL);
    gl->BindBuffer(GL_ARRAY_BUFFER, 0);
    ctx->index_capacity = (int)cap;
    return sp__gl_check(ctx, "point index buffer");
}

static sp_result sp__depth_buffer(sp_context *ctx, int w, int h)
{
    sp_gl *gl = &ctx->gl;
    if (ctx->depth_rb && ctx->depth_w == w && ctx->depth_h == h) return SP_OK;
    if (!ctx->depth_rb) {
        gl->GenRenderbuffers(1, &ctx->depth_rb);
        ctx->counts.buffers++;
    }
    gl->BindRenderbuffer(GL_RENDERBUFFER, ctx->depth_rb);
    gl->RenderbufferStorage(GL_RENDERBUFFER, GL_DEPTH_COMPONENT24, w, h);
    gl->BindRenderbuffer(GL_RENDERBUFFER, 0);
    ctx->depth_w = w;
    ctx->depth_h = h;
    return sp__gl_check(ctx, "depth buffer");
}

sp_result sp_draw(sp_context *ctx, sp_program *prog, sp_texture **targets, int n,
                  const sp_draw_desc *desc)
{
    SP_CHECK_PTR(prog);
    SP_CHECK_PTR(targets);
    SP_CHECK_PTR(desc);
    SP_TRY(sp__bind(ctx));
    if (prog->ctx != ctx) return sp__fail(SP_ERR_INVALID_ARGUMENT, "program %s belongs to another context", prog->name);
    int maxn = ctx->info.max_draw_buffers < SP_MAX_TARGETS ? ctx->info.max_draw_buffers : SP_MAX_TARGETS;
    if (n < 1 || n > maxn)
        return sp__fail(SP_ERR_OUT_OF_RANGE, "target_count = %d: must be in [1, %d]", n, maxn);
    if (desc->primitive != SP_PRIMITIVE_FULLSCREEN && desc->primitive != SP_PRIMITIVE_POINTS)
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "primitive = %d: must be 0 (fullscreen) or 1 (points)",
                        desc->primitive);
    if (desc->primitive == SP_PRIMITIVE_POINTS && (desc->count < 0 || desc->count > SP_FLOAT_EXACT_INT))
        return sp__fail(SP_ERR_OUT_OF_RANGE,
                        "count = %d: must be in [0, %d] (the float index attribute is exact below 2^24)",
                        desc->count, SP_FLOAT_EXACT_INT);
    if (desc->blend != SP_BLEND_NONE && desc->blend != SP_BLEND_ADD)
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "blend = %d: must be 0 (none) or 1 (add)", desc->blend);
    if (desc->clear && !sp__all_finite(desc->clear_color, 4))
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "clear_color is not finite");
    int w = 0, h = 0;
    for (int i = 0; i < n; ++i) {
        if (!targets[i]) return sp__fail(SP_ERR_INVALID_ARGUMENT, "targets[%d] is NULL", i);
        if (targets[i]->ctx != ctx) return sp__fail(SP_ERR_INVALID_ARGUMENT, "targets[%d] belongs to another context", i);
        if (i == 0) {
            w = targets[0]->width;
            h = targets[0]->height;
        } else if (targets[i]->width != w || targets[i]->height != h) {
            return sp__fail(SP_ERR_INVALID_ARGUMENT, "targets[%d] is %dx%d, targets[0] is %dx%d: sizes must match",
                            i, targets[i]->width, targets[i]->height, w, h);
        }
        for (int u = 0; u < SP_MAX_TEXTURE_UNITS; ++u)
            if (prog->units[u] == targets[i])
                return sp__fail(SP_ERR_INVALID_ARGUMENT,
                                "targets[%d] is also sampled on unit %d by %s: use a ping-pong pair", i, u,
                                prog->name);
    }
    if (desc->primitive == SP_PRIMITIVE_POINTS) SP_TRY(sp__index_buffer(ctx, desc->count));
    sp_gl *gl = &ctx->gl;
    gl->BindFramebuffer(GL_FRAMEBUFFER, ctx->fbo);
    GLenum bufs[SP_MAX_TARGETS];
    for (int i = 0; i < SP_MAX_TARGETS; ++i) {
        gl->FramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0 + (GLenum)i, GL_TEXTURE_2D,
                                 i < n ? targets[i]->id : 0, 0);
        bufs[i] = GL_COLOR_ATTACHMENT0 + (GLenum)i;
    }
    if (desc->depth_test) SP_TRY(sp__depth_buffer(ctx, w, h));
    gl->FramebufferRenderbuffer(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER,
                                desc->depth_test ? ctx->depth_rb : 0);
    gl->DrawBuffers(n, bufs);
    GLenum st = gl->CheckFramebufferStatus(GL_FRAMEBUFFER);
    if (st != GL_FRAMEBUFFER_COMPLETE) {
        gl->BindFramebuffer(GL_FRAMEBUFFER, 0);
        return sp__fail(SP_ERR_FRAMEBUFFER, "%s: %s (0x%04x)", prog->name, sp__fb_status_name(st), st);
    }
    gl->Viewport(0, 0, w, h);
    if (desc->clear)
        for (int i = 0; i < n; ++i) gl->ClearBufferfv(GL_COLOR, i, desc->clear_color);
    if (desc->depth_test) {
        gl->Enable(GL_DEPTH_TEST);
        gl->DepthFunc(GL_LESS);
        gl->DepthMask(GL_TRUE);
        gl->ClearDepth(1.0);
        gl->Clear(GL_DEPTH_BUFFER_BIT);
    } else {
        gl->Disable(GL_DEPTH_TEST);
    }
    if (desc->blend == SP_BLEND_ADD) {
        gl->Enable(GL_BLEND);
        gl->BlendEquation(GL_FUNC_ADD);
        gl->BlendFunc(GL_ONE, GL_ONE);
    } else {
        gl->Disable(GL_BLEND);
    }
    gl->UseProgram(prog->id);
    for (int u = 0; u < SP_MAX_TEXTURE_UNITS; ++u) {
        gl->ActiveTexture(GL_TEXTURE0 + (GLenum)u);
        gl->BindTexture(GL_TEXTURE_2D, prog->units[u] ? prog->units[u]->id : 0);
    }
    gl->ActiveTexture(GL_TEXTURE0);
    gl->BindVertexArray(ctx->vao);
    /* only the attribute the primitive has data for is enabled: the corner
     * buffer holds 3 vertices, the index buffer index_capacity */
    if (desc->primitive == SP_PRIMITIVE_FULLSCREEN) {
        gl->EnableVertexAttribArray(SP_ATTRIB_CORNER);
        gl->DisableVertexAttribArray(SP_ATTRIB_INDEX);
        gl->DrawArrays(GL_TRIANGLES, 0, 3); /* one triangle covering the target */
    } else if (desc->count > 0) {
        gl->DisableVertexAttribArray(SP_ATTRIB_CORNER);
        gl->EnableVertexAttribArray(SP_ATTRIB_INDEX);
        gl->DrawArrays(GL_POINTS, 0, desc->count);
    }
    gl->Disable(GL_BLEND);
    gl->Disable(GL_DEPTH_TEST);
    gl->BindFramebuffer(GL_FRAMEBUFFER, 0);
    if (prog->record >= 0) { /* what the Shader Model 3.0 profile checks of the draw state */
        sp_program_record *rec = &ctx->records[prog->record];
        rec->draws++;
        if (n > rec->max_targets) rec->max_targets = n;
        for (int i = 0; i < n && desc->blend == SP_BLEND_ADD; ++i)
            if (targets[i]->format == SP_FORMAT_RGBA32F) {
                rec->blend_fp32++;
                break;
            }
        for (int u = 0; u < SP_MAX_TEXTURE_UNITS && desc->primitive == SP_PRIMITIVE_POINTS; ++u)
            if (prog->units[u] && prog->units[u]->format != SP_FORMAT_RGBA32F) {
                rec->points_fp16_textures++;
                break;
            }
    }
    return sp__gl_check(ctx, prog->name);
}

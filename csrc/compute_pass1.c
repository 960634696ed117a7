/* compute_pass1.c - pass 1 of the image-space search (3.6.4, Figure 21 step
 * 1) by compute (sp_neighbours_desc.pass1 = SP_PASS1_COMPUTE; DEVIATIONS
 * N-COMPUTE-PASS1, outside the Shader Model 3.0 profile): glsl/pass1.comp
 * writes the same RGBA32F position image as the point pass, so pass 2
 * (scatter or gather) and Eq 47 run unchanged. Two 32-bit atomic passes
 * (depth, then the index at equal depth, whose first comer writes the
 * pixel) and a mending pass over the ties alone, dispatched indirectly by
 * the groups the index pass counted: llvmpipe (Mesa 22.3) has
 * GL_ARB_gpu_shader_int64 but no 64-bit atomics (GL_NV_shader_atomic_int64),
 * so the one-pass 64-bit key is not built. */
#include "compute.h"
#include "neighbours_internal.h"

#include <stdlib.h>

struct sp__pass1 {
    sp__cs cs;
    GLuint ties;      /* a pixel per tie stage 1 met: at most one per particle */
    GLuint tie_args;  /* the tie dispatch's x, y, z (glDispatchComputeIndirect), then the ties */
};

static void sp__pass1_release(struct sp__pass1 *p)
{
    if (p->ties && sp__bind(p->cs.ctx) == SP_OK) {
        GLuint b[2] = {p->ties, p->tie_args};
        p->cs.ctx->gl.DeleteBuffers(2, b);
        p->cs.ctx->counts.buffers -= 2;
    }
    p->ties = p->tie_args = 0;
    sp__cs_release(&p->cs);
}

sp_result sp__pass1_compute_create(sp_neighbours *n)
{
    sp_context *ctx = n->surface->ctx;
    if (n->desc.layers != 1)
        return sp__fail(SP_ERR_INVALID_ARGUMENT,
                        "pass1 = 1 (compute) with layers = %d: the compute pass 1 builds one image (layers = 1)",
                        n->desc.layers);
    SP_TRY(sp__compute_require(ctx, "pass1 = 1 (compute)"));
    struct sp__pass1 *p = calloc(1, sizeof *p);
    if (!p) return sp__fail(SP_ERR_OUT_OF_MEMORY, "pass1 compute: out of memory");
    sp_result r = sp__cs_create(ctx, "pass1.comp", "", &p->cs);
    if (r == SP_OK) r = sp__cs_keys(&p->cs, n->desc.resolution * n->desc.resolution);
    if (r == SP_OK) {
        sp_gl *gl = &ctx->gl;
        GLuint b[2];
        gl->GenBuffers(2, b);
        ctx->counts.buffers += 2;
        p->ties = b[0];
        p->tie_args = b[1];
        gl->BindBuffer(GL_SHADER_STORAGE_BUFFER, p->ties);
        gl->BufferData(GL_SHADER_STORAGE_BUFFER, (GLsizeiptr)n->surface->width * n->surface->height * 4, NULL,
                       GL_DYNAMIC_COPY);
        gl->BindBuffer(GL_SHADER_STORAGE_BUFFER, p->tie_args);
        static const GLuint args[4] = {0u, 1u, 1u, 0u};   /* 0 x 1 x 1 groups, no ties */
        gl->BufferData(GL_SHADER_STORAGE_BUFFER, sizeof args, args, GL_DYNAMIC_COPY);
        gl->BindBuffer(GL_SHADER_STORAGE_BUFFER, 0);
        r = sp__gl_check(ctx, "pass1 compute tie buffers");
    }
    if (r != SP_OK) {
        sp__pass1_release(p);
        free(p);
        return r;
    }
    n->pass1_cs = p;
    n->surface->stats.program_builds += 3;
    return SP_OK;
}

/* The three stages over `count` particles into `target`; with `timing`,
 * glFinish after each (the prepare's clears counted in stage 0). */
static sp_result sp__pass1_dispatch(struct sp__pass1 *p, int count, sp_texture *target, int timing)
{
    sp__cs *cs = &p->cs;
    sp_gl *gl = &cs->ctx->gl;
    double t0 = cs->t_prepare;
    /* both keys empty for stage 0 (a fill: cheaper than the winners'
     * resets); no ties yet: the tie dispatch's x and the tie count to 0
     * (fills on the GPU, no upload; y and z stay 1 from the creation) */
    static const GLuint empty = 0xffffffffu, zero = 0u;
    for (int k = 0; k < 2; ++k) {
        gl->BindBuffer(GL_SHADER_STORAGE_BUFFER, cs->buffers[k]);
        cs->gl.ClearBufferData(GL_SHADER_STORAGE_BUFFER, GL_R32UI, GL_RED_INTEGER, GL_UNSIGNED_INT, &empty);
    }
    gl->BindBuffer(GL_SHADER_STORAGE_BUFFER, p->tie_args);
    for (int at = 0; at < 16; at += 12)
        cs->gl.ClearBufferSubData(GL_SHADER_STORAGE_BUFFER, GL_R32UI, at, 4, GL_RED_INTEGER, GL_UNSIGNED_INT, &zero);
    gl->BindBuffer(GL_SHADER_STORAGE_BUFFER, 0);
    const GLuint ssbo[4] = {cs->buffers[0], cs->buffers[1], p->ties, p->tie_args};
    for (int k = 0; k < 4; ++k) cs->gl.BindBufferBase(GL_SHADER_STORAGE_BUFFER, (GLuint)k, ssbo[k]);
    GLenum format = sp__cs_format(target->format);
    cs->gl.BindImageTexture(0, target->id, 0, GL_FALSE, 0, GL_WRITE_ONLY, format);
    const GLuint groups = (GLuint)(count + SP_CS_GROUP_1D - 1) / SP_CS_GROUP_1D;
    for (int k = 0; k < 3; ++k) {
        gl->UseProgram(cs->stage[k]);
        if (k < 2) {
            if (groups > 0) cs->gl.DispatchCompute(groups, 1, 1);
            /* the next stage reads the keys, stage 2's dispatch the tie count, and
             * stage 2's image stores come after stage 1's */
            cs->gl.MemoryBarrier(GL_SHADER_STORAGE_BARRIER_BIT | GL_COMMAND_BARRIER_BIT |
                                 GL_SHADER_IMAGE_ACCESS_BARRIER_BIT);
        } else {
            gl->BindBuffer(GL_DISPATCH_INDIRECT_BUFFER, p->tie_args);
            cs->gl.DispatchComputeIndirect(0);
            gl->BindBuffer(GL_DISPATCH_INDIRECT_BUFFER, 0);
            /* texture reads, draws and read-backs see the image */
            cs->gl.MemoryBarrier(GL_TEXTURE_FETCH_BARRIER_BIT | GL_FRAMEBUFFER_BARRIER_BIT |
                                 GL_TEXTURE_UPDATE_BARRIER_BIT | GL_SHADER_IMAGE_ACCESS_BARRIER_BIT |
                                 GL_SHADER_STORAGE_BARRIER_BIT);
        }
        if (timing) {
            gl->Finish();
            double t1 = sp__now_ms();
            cs->dispatch_ms[k] += t1 - t0;
            t0 = t1;
        }
    }
    sp__cs_unbind(cs, format, 4, 4, 4);
    return sp__gl_check(cs->ctx, "compute pass 1");
}

sp_result sp__pass1_compute_run(sp_neighbours *n, sp_texture *pos)
{
    struct sp__pass1 *p1 = n->pass1_cs;
    sp__cs *cs = &p1->cs;
    sp_surface *s = n->surface;
    int R = n->desc.resolution;
    static const float empty[4] = {0.0f, 0.0f, 0.0f, -1.0f};   /* index -1: empty pixel */
    SP_TRY(sp__cs_prepare(cs, n->image[0], empty));
    for (int k = 0; k < 3; ++k) {
        GLuint p = cs->stage[k];
        sp__cs_set_int2(cs, p, "u_state_size", s->width, s->height);
        sp__cs_set_int(cs, p, "u_count", s->desc.particle_count);
        sp__cs_set_mat4(cs, p, "u_ortho", n->ortho);
        sp__cs_set_int2(cs, p, "u_image_size", R, R);
        sp__cs_set_texture(cs, p, "u_position", 0, pos);
    }
    double before[3] = {cs->dispatch_ms[0], cs->dispatch_ms[1], cs->dispatch_ms[2]};
    SP_TRY(sp__pass1_dispatch(p1, s->desc.particle_count, n->image[0], s->desc.timing));
    for (int k = 0; k < 3; ++k) n->stats.pass1_stage_ms[k] += cs->dispatch_ms[k] - before[k];
    return SP_OK;
}

void sp__pass1_compute_destroy(sp_neighbours *n)
{
    if (!n->pass1_cs) return;
    sp__pass1_release(n->pass1_cs);
    free(n->pass1_cs);
    n->pass1_cs = NULL;
}

/* compute_pass1.c - pass 1 of the image-space search (3.6.4, Figure 21 step
 * 1) by compute (sp_neighbours_desc.pass1 = SP_PASS1_COMPUTE; DEVIATIONS
 * N-COMPUTE-PASS1, outside the Shader Model 3.0 profile): glsl/pass1.comp
 * writes the same RGBA32F position image as the point pass, so pass 2
 * (scatter or gather) and Eq 47 run unchanged. Two 32-bit atomic passes
 * (depth, then the index at equal depth) and a resolve: llvmpipe (Mesa
 * 22.3) has GL_ARB_gpu_shader_int64 but no 64-bit atomics
 * (GL_NV_shader_atomic_int64), so the one-pass 64-bit key is not built. */
#include "compute.h"
#include "neighbours_internal.h"

#include <stdlib.h>

sp_result sp__pass1_compute_create(sp_neighbours *n)
{
    sp_context *ctx = n->surface->ctx;
    if (n->desc.layers != 1)
        return sp__fail(SP_ERR_INVALID_ARGUMENT,
                        "pass1 = 1 (compute) with layers = %d: the compute pass 1 builds one image (layers = 1)",
                        n->desc.layers);
    SP_TRY(sp__compute_require(ctx, "pass1 = 1 (compute)"));
    sp__cs *cs = calloc(1, sizeof *cs);
    if (!cs) return sp__fail(SP_ERR_OUT_OF_MEMORY, "pass1 compute: out of memory");
    sp_result r = sp__cs_create(ctx, "pass1.comp", "", cs);
    if (r == SP_OK) r = sp__cs_keys(cs, n->desc.resolution * n->desc.resolution);
    if (r != SP_OK) {
        sp__cs_release(cs);
        free(cs);
        return r;
    }
    n->pass1_cs = cs;
    n->surface->stats.program_builds += 3;
    return SP_OK;
}

sp_result sp__pass1_compute_run(sp_neighbours *n, sp_texture *pos)
{
    sp__cs *cs = n->pass1_cs;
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
    SP_TRY(sp__cs_run(cs, s->desc.particle_count, n->image[0], s->desc.timing));
    for (int k = 0; k < 3; ++k) n->stats.pass1_stage_ms[k] += cs->dispatch_ms[k] - before[k];
    return SP_OK;
}

void sp__pass1_compute_destroy(sp_neighbours *n)
{
    if (!n->pass1_cs) return;
    sp__cs_release(n->pass1_cs);
    free(n->pass1_cs);
    n->pass1_cs = NULL;
}

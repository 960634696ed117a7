/* neighbours_sizes.c - changing h', the position image's resolution and
 * the repulsion strength of a live neighbour search (sizes that
 * follow the surface are re-evaluated when it grows or shrinks). The
 * particles' P_repulsion is kept; the pass-1 and pass-2 images are made
 * anew only when the resolution changes. */
#include "neighbours_internal.h"

sp_result sp_neighbours_set_sizes(sp_neighbours *n, float radius, int resolution, float strength)
{
    SP_CHECK_PTR(n);
    sp_context *ctx = n->surface->ctx;
    /* 0 keeps a size; any other value is checked against the parameter table
     * (the bounds sp_neighbours_create applies) and the context's limit */
    if (resolution != 0) SP_TRY(sp__param_check_value("sp_neighbours_desc", "resolution", resolution));
    if (radius != 0) SP_TRY(sp__param_check_value("sp_neighbours_desc", "radius", radius));
    if (strength != 0) SP_TRY(sp__param_check_value("sp_neighbours_desc", "strength", strength));
    int max = ctx->info.max_texture_size;
    if (resolution > max)
        return sp__fail(SP_ERR_LIMIT, "resolution = %d: must be in [16, %d] (GL_MAX_TEXTURE_SIZE), or 0 to keep %d",
                        resolution, max, n->desc.resolution);
    if (resolution != 0 && resolution != n->desc.resolution) {
        SP_TRY(sp__bind(ctx));
        sp_texture *image[SP_MAX_LAYERS] = {0}, *accum[SP_MAX_LAYERS] = {0};
        sp_result r = SP_OK;
        for (int k = 0; k < n->desc.layers && r == SP_OK; ++k) {
            r = sp_texture_create(ctx, resolution, resolution, SP_FORMAT_RGBA32F, &image[k]);
            /* pass 2's target keeps its format (RGBA16F unless accumulate_fp32, N-SM3-BLEND) */
            if (r == SP_OK && n->accum[k])     /* the gather search has none */
                r = sp_texture_create(ctx, resolution, resolution,
                                      n->desc.accumulate_fp32 ? SP_FORMAT_RGBA32F : SP_FORMAT_RGBA16F, &accum[k]);
        }
        if (r != SP_OK) {
            for (int k = 0; k < SP_MAX_LAYERS; ++k) {
                sp_texture_destroy(image[k]);
                sp_texture_destroy(accum[k]);
            }
            return r;
        }
        for (int k = 0; k < SP_MAX_LAYERS; ++k) {
            sp_texture_destroy(n->image[k]);
            sp_texture_destroy(n->accum[k]);
            n->image[k] = image[k];
            n->accum[k] = accum[k];
        }
        n->desc.resolution = resolution;
    }
    if (radius != 0) {
        /* the repulsion limit keeps its ratio to h' (0.25 h' / dt by default) */
        n->desc.max_speed *= radius / n->desc.radius;
        n->desc.radius = radius;
    }
    if (strength != 0) n->desc.strength = strength;
    return SP_OK;
}

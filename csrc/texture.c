/* texture.c - RGBA32F (and RGBA16F, RGBA8 for display) 2D textures: creation, upload, readback.
 * All data textures use nearest filtering and clamp-to-edge, so texture()
 * with a texel-centre coordinate returns the stored value exactly (the
 * Shader Model 3.0 way of reading data, 3.6.3). */
#include "gl.h"

#include <stdlib.h>
#include <string.h>

static GLenum sp__internal_format(int format)
{
    return format == SP_FORMAT_RGBA16F ? GL_RGBA16F : format == SP_FORMAT_RGBA8 ? GL_RGBA8 : GL_RGBA32F;
}

sp_result sp_texture_create(sp_context *ctx, int width, int height, int format, sp_texture **out)
{
    SP_CHECK_PTR(out);
    *out = NULL;
    SP_TRY(sp__bind(ctx));
    int max = ctx->info.max_texture_size;
    if (width < 1) return sp__fail(SP_ERR_OUT_OF_RANGE, "width = %d: must be in [1, %d]", width, max);
    if (height < 1) return sp__fail(SP_ERR_OUT_OF_RANGE, "height = %d: must be in [1, %d]", height, max);
    if (width > max)
        return sp__fail(SP_ERR_LIMIT, "width = %d exceeds GL_MAX_TEXTURE_SIZE = %d", width, max);
    if (height > max)
        return sp__fail(SP_ERR_LIMIT, "height = %d exceeds GL_MAX_TEXTURE_SIZE = %d", height, max);
    if (format != SP_FORMAT_RGBA32F && format != SP_FORMAT_RGBA16F && format != SP_FORMAT_RGBA8)
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "format = %d: must be 0 (RGBA32F), 1 (RGBA16F) or 2 (RGBA8)",
                        format);
    sp_texture *t = calloc(1, sizeof *t);
    if (!t) return sp__fail(SP_ERR_OUT_OF_MEMORY, "sp_texture_create: out of memory");
    sp_gl *gl = &ctx->gl;
    gl->GenTextures(1, &t->id);
    gl->BindTexture(GL_TEXTURE_2D, t->id);
    gl->TexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
    gl->TexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
    gl->TexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
    gl->TexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
    gl->TexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAX_LEVEL, 0);
    gl->TexImage2D(GL_TEXTURE_2D, 0, (GLint)sp__internal_format(format), width, height, 0, GL_RGBA,
                   GL_FLOAT, NULL);
    gl->BindTexture(GL_TEXTURE_2D, 0);
    sp_result r = sp__gl_check(ctx, "sp_texture_create");
    if (r != SP_OK) {
        gl->DeleteTextures(1, &t->id);
        free(t);
        return r;
    }
    t->ctx = ctx;
    t->width = width;
    t->height = height;
    t->format = format;
    ctx->counts.textures++;
    *out = t;
    return SP_OK;
}

void sp_texture_destroy(sp_texture *t)
{
    if (!t) return;
    if (sp__bind(t->ctx) == SP_OK) {
        t->ctx->gl.DeleteTextures(1, &t->id);
        t->ctx->counts.textures--;
    }
    free(t);
}

sp_result sp_texture_size(sp_texture *t, int *width, int *height)
{
    SP_CHECK_PTR(t);
    if (width) *width = t->width;
    if (height) *height = t->height;
    return SP_OK;
}

static sp_result sp__check_count(sp_texture *t, size_t count, const char *what)
{
    size_t want = (size_t)t->width * (size_t)t->height * 4u;
    if (count != want)
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "%s: count_floats = %zu, the %dx%d texture holds %zu",
                        what, count, t->width, t->height, want);
    return SP_OK;
}

sp_result sp_texture_upload(sp_texture *t, const float *rgba, size_t count)
{
    SP_CHECK_PTR(t);
    SP_CHECK_PTR(rgba);
    SP_TRY(sp__check_count(t, count, "sp_texture_upload"));
    for (size_t i = 0; i < count; ++i)
        if (!isfinite(rgba[i]))
            return sp__fail(SP_ERR_INVALID_ARGUMENT,
                            "sp_texture_upload: value %zu (texel %zu, channel %zu) is not finite", i,
                            i / 4, i % 4);
    return sp__texture_upload_rows(t, t->height, rgba);
}

sp_result sp__texture_upload_rows(sp_texture *t, int rows, const float *rgba)
{
    if (rows < 0 || rows > t->height)
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "texture upload: rows = %d: must be in [0, %d]", rows, t->height);
    SP_TRY(sp__bind(t->ctx));
    sp_gl *gl = &t->ctx->gl;
    gl->PixelStorei(GL_UNPACK_ALIGNMENT, 4);
    gl->BindTexture(GL_TEXTURE_2D, t->id);
    gl->TexSubImage2D(GL_TEXTURE_2D, 0, 0, 0, t->width, rows, GL_RGBA, GL_FLOAT, rgba);
    gl->BindTexture(GL_TEXTURE_2D, 0);
    return sp__gl_check(t->ctx, "texture upload");
}

sp_result sp_texture_read(sp_texture *t, float *rgba, size_t count)
{
    SP_CHECK_PTR(t);
    SP_CHECK_PTR(rgba);
    SP_TRY(sp__check_count(t, count, "sp_texture_read"));
    SP_TRY(sp__bind(t->ctx));
    sp_gl *gl = &t->ctx->gl;
    gl->PixelStorei(GL_PACK_ALIGNMENT, 4);
    gl->BindTexture(GL_TEXTURE_2D, t->id);
    gl->GetTexImage(GL_TEXTURE_2D, 0, GL_RGBA, GL_FLOAT, rgba);
    gl->BindTexture(GL_TEXTURE_2D, 0);
    return sp__gl_check(t->ctx, "sp_texture_read");
}

sp_result sp_texture_clear(sp_texture *t, const float rgba[4])
{
    SP_CHECK_PTR(t);
    SP_CHECK_PTR(rgba);
    if (!sp__all_finite(rgba, 4))
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "sp_texture_clear: rgba is not finite");
    SP_TRY(sp__bind(t->ctx));
    sp_gl *gl = &t->ctx->gl;
    gl->BindFramebuffer(GL_FRAMEBUFFER, t->ctx->fbo);
    gl->FramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_TEXTURE_2D, t->id, 0);
    GLenum buf = GL_COLOR_ATTACHMENT0;
    gl->DrawBuffers(1, &buf);
    gl->ClearBufferfv(GL_COLOR, 0, rgba);
    gl->FramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_TEXTURE_2D, 0, 0);
    gl->BindFramebuffer(GL_FRAMEBUFFER, 0);
    return sp__gl_check(t->ctx, "sp_texture_clear");
}

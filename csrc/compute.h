/* compute.h - the compute-shader options beside the faithful point passes
 * (outside the Shader Model 3.0 profile, docs/SM3_PROFILE.md): pass 1 of
 * 3.6.4 (compute_pass1.c: closest-point compute rasterisation after
 * Schuetz, Kerbl and Wimmer 2021: an atomicMin of a 24-bit depth per pixel,
 * then an atomicMin of the index at equal depth whose first comer writes
 * the pixel, ties mended by an indirect dispatch) and the
 * display render (compute_render.c: a tiled gather rasteriser). Shared
 * pieces here (compute.c). Not installed. */
#ifndef SURFPART_COMPUTE_H
#define SURFPART_COMPUTE_H

#include "gl.h"

#define SP_CS_GROUP_1D 64   /* invocations per work group over the particles */

/* The GL 4.3 entry points the compute options call, loaded when one is
 * made (a 3.3 context never needs them). */
typedef struct sp__cs_gl {
    void(APIENTRYP DispatchCompute)(GLuint x, GLuint y, GLuint z);
    void(APIENTRYP MemoryBarrier)(GLbitfield barriers);
    void(APIENTRYP BindBufferBase)(GLenum target, GLuint index, GLuint buffer);
    void(APIENTRYP BindImageTexture)(GLuint unit, GLuint texture, GLint level, GLboolean layered, GLint layer,
                                     GLenum access, GLenum format);
    void(APIENTRYP Uniform2i)(GLint loc, GLint x, GLint y);
    void(APIENTRYP Uniform1ui)(GLint loc, GLuint v);
    void(APIENTRYP ClearTexImage)(GLuint texture, GLint level, GLenum format, GLenum type, const void *data);
    void(APIENTRYP TexBuffer)(GLenum target, GLenum internalformat, GLuint buffer);
    void(APIENTRYP ClearBufferData)(GLenum target, GLenum internalformat, GLenum format, GLenum type,
                                    const void *data);
    void(APIENTRYP DispatchComputeIndirect)(GLintptr offset);
    void(APIENTRYP ClearBufferSubData)(GLenum target, GLenum internalformat, GLintptr offset, GLsizeiptr size,
                                       GLenum format, GLenum type, const void *data);
} sp__cs_gl;

/* Two per-pixel key buffers (depth, index; pass2_bench.c: the sums and
 * counts) and up to three programs, the stages of one file. */
typedef struct sp__cs {
    sp_context *ctx;
    sp__cs_gl gl;
    GLuint buffers[2];
    int pixels;             /* capacity of each buffer, in uint32 */
    GLuint stage[3];
    double dispatch_ms[3];  /* with timing: glFinish-fenced time of each stage, summed */
    double t_prepare;       /* when sp__cs_prepare began */
} sp__cs;

/* SP_ERR_LIMIT naming `option` unless the context has GL 4.3 compute
 * (sp_context_info.compute). */
sp_result sp__compute_require(sp_context *ctx, const char *option);
/* Loads the entry points the compute options call. */
sp_result sp__cs_load(sp_context *ctx, sp__cs_gl *gl, const char *file);
/* One program: glsl/`file` (includes expanded, shader.c's compile and link)
 * under "#version 430 core" with SP_STAGE `stage`, SP_LOCAL_X
 * (SP_CS_GROUP_1D), SP_LOCAL_Y (1) and `defines`. */
sp_result sp__cs_program(sp_context *ctx, const char *file, int stage, const char *defines, GLuint *out);
/* Loads the entry points and builds the three stages of `file` with `defines`. */
sp_result sp__cs_create(sp_context *ctx, const char *file, const char *defines, sp__cs *cs);
void sp__cs_release(sp__cs *cs);
/* Grows both key buffers to `pixels` entries, filled with 0xffffffff (empty). */
sp_result sp__cs_keys(sp__cs *cs, int pixels);
/* First: grows the keys to the target's pixels and clears `target` to
 * `clear` (it binds textures: call it before setting the programs' units). */
sp_result sp__cs_prepare(sp__cs *cs, sp_texture *target, const float clear[4]);
/* Uniform helpers on one program (the location is looked up each call: a
 * handful per frame). */
void sp__cs_set_int2(sp__cs *cs, GLuint p, const char *name, int x, int y);
void sp__cs_set_int(sp__cs *cs, GLuint p, const char *name, int v);
void sp__cs_set_float(sp__cs *cs, GLuint p, const char *name, int n, const float *v);
void sp__cs_set_mat4(sp__cs *cs, GLuint p, const char *name, const float *m);
void sp__cs_set_texture(sp__cs *cs, GLuint p, const char *name, int unit, const sp_texture *t);
/* The GL internal format of an sp_format. */
GLenum sp__cs_format(int format);
/* After a run: image unit 0 (`format`), storage buffers 0..buffers-1 and
 * texture units 0..units-1 unbound (units from `first_buffer_unit` on are
 * buffer textures), unit 0 active again: later draws see none of them. */
void sp__cs_unbind(sp__cs *cs, GLenum format, int buffers, int units, int first_buffer_unit);

/* compute_pass1.c: the option sp_neighbours_desc.pass1 = SP_PASS1_COMPUTE. */
struct sp_neighbours;
struct sp__pass1;
sp_result sp__pass1_compute_create(struct sp_neighbours *n);
sp_result sp__pass1_compute_run(struct sp_neighbours *n, sp_texture *pos);
void sp__pass1_compute_destroy(struct sp_neighbours *n);

/* compute_render.c: sp_camera.rasteriser = SP_RASTER_COMPUTE. */
struct sp_surface;
sp_result sp__render_compute(struct sp_surface *s, const sp_camera *c, sp_texture *target);
void sp__render_compute_destroy(struct sp_surface *s);

#endif

/* compute_render.c - the display render of render.c (3.6.1; lit, culled
 * discs of glsl/sprite.*) by compute rasterisation (sp_camera.rasteriser =
 * SP_RASTER_COMPUTE; DEVIATIONS N-COMPUTE-RENDER, outside the Shader Model
 * 3.0 profile): glsl/raster_tiled.comp bins the discs into fixed-size
 * per-tile bins (a slot by atomicAdd) and resolves each tile in one work
 * group, a column of pixels an invocation, keeping the front-most disc
 * (24-bit depth, then the lowest index) in registers; sprite.frag's colour,
 * one a disc, computed once per particle. The target is cleared to the
 * background (glClearTexImage): a tile with an empty bin returns at once,
 * the others write their covered pixels. Programs are built on first
 * use: the set-up once per camera mode (llvmpipe runs every branch of a
 * uniform `if`: one mode's colour alone took 3-9 % less time), the resolve once
 * per target format; the buffers grow with the target (docs/COMPUTE.md). */
#include "compute.h"
#include "surface_internal.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* A tile: 8 pixels across (the invocations of a resolve work group: one
 * 8-wide SIMD row on llvmpipe's 256-bit vectors) and 16 down (the rows each
 * invocation keeps; raster_tiled.comp takes 8 or 16). Measured against 8x8,
 * 16x8, 16x16, 32x16, 16x32, 32x32 and 8x32 at 65536 particles, 512x512
 * (docs/COMPUTE.md). */
#define SP__TILE_W 8
#define SP__TILE_H 16
#define SP__BIN_MIN 1024    /* entries a bin holds: at least this, */
#define SP__BIN_PER_MEAN 8  /* or this many times the particles a tile on average */
#define SP__ENTRY_BYTES 16  /* a bin entry: centre, half size and depth packed, index (raster_tiled.comp) */
#define SP__BINS_MAX (1 << 24)   /* entries in all bins at most (256 MiB): a smaller bin overflows sooner */

enum { SP__B_COUNT, SP__B_BINS, SP__B_DISC, SP__B_COLOUR, SP__NBUF };

struct sp__render_cs {
    sp__cs cs;                /* ctx, entry points; stage[m]: set-up and binning for camera.mode m */
    GLuint resolve[3];        /* stage 1 by sp_format of the target; 0: not built */
    GLuint buffers[SP__NBUF];
    GLuint views[3];          /* buffer textures over the bins, discs, colours */
    int tiles, particles;     /* the sizes the buffers hold */
    size_t entries;           /* bin entries the bins buffer holds */
    unsigned capacity;        /* entries a bin, for this target */
};

static const char *sp__file = "raster_tiled.comp";

void sp__render_compute_destroy(sp_surface *s)
{
    struct sp__render_cs *rc = s->render_cs;
    if (!rc) return;
    if (rc->cs.ctx && sp__bind(rc->cs.ctx) == SP_OK) {
        sp_gl *gl = &rc->cs.ctx->gl;
        for (int f = 0; f < 3; ++f)
            if (rc->resolve[f]) {
                gl->DeleteProgram(rc->resolve[f]);
                rc->cs.ctx->counts.programs--;
            }
        if (rc->buffers[0]) {
            gl->DeleteBuffers(SP__NBUF, rc->buffers);
            rc->cs.ctx->counts.buffers -= SP__NBUF;
        }
        if (rc->views[0]) {
            gl->DeleteTextures(3, rc->views);
            rc->cs.ctx->counts.textures -= 3;
        }
    }
    sp__cs_release(&rc->cs);
    free(rc);
    s->render_cs = NULL;
}

static void sp__buffer(sp_gl *gl, GLuint b, size_t bytes, int zero)
{
    void *fill = zero ? calloc(1, bytes) : NULL;
    gl->BindBuffer(GL_SHADER_STORAGE_BUFFER, b);
    gl->BufferData(GL_SHADER_STORAGE_BUFFER, (GLsizeiptr)bytes, fill, GL_DYNAMIC_COPY);
    free(fill);
}

/* The buffers for `particles` and `tiles` and the bins' capacity for
 * them; the buffers are remade only when they are too small (a target that
 * shrinks reuses them). */
static sp_result sp__render_buffers(struct sp__render_cs *rc, int particles, int tiles)
{
    double cap = (double)SP__BIN_PER_MEAN * particles / tiles;
    if (cap < SP__BIN_MIN) cap = SP__BIN_MIN;
    if (cap * tiles > SP__BINS_MAX) cap = (double)(SP__BINS_MAX / tiles);
    if (cap < 1) cap = 1;
    rc->capacity = (unsigned)cap;
    size_t entries = (size_t)tiles * rc->capacity;
    if (rc->buffers[0] && particles <= rc->particles && tiles <= rc->tiles && entries <= rc->entries) return SP_OK;
    sp_context *ctx = rc->cs.ctx;
    sp_gl *gl = &ctx->gl;
    if (!rc->buffers[0]) {
        gl->GenBuffers(SP__NBUF, rc->buffers);
        ctx->counts.buffers += SP__NBUF;
        gl->GenTextures(3, rc->views);
        ctx->counts.textures += 3;
    }
    sp__buffer(gl, rc->buffers[SP__B_COUNT], (size_t)tiles * 4, 1);
    sp__buffer(gl, rc->buffers[SP__B_BINS], entries * SP__ENTRY_BYTES, 0);
    sp__buffer(gl, rc->buffers[SP__B_DISC], (size_t)particles * 16, 0);
    sp__buffer(gl, rc->buffers[SP__B_COLOUR], (size_t)particles * 16, 0);
    gl->BindBuffer(GL_SHADER_STORAGE_BUFFER, 0);
    for (int k = 0; k < 3; ++k) {
        gl->BindTexture(GL_TEXTURE_BUFFER, rc->views[k]);
        rc->cs.gl.TexBuffer(GL_TEXTURE_BUFFER, k == 0 ? GL_RGBA32UI : GL_RGBA32F, rc->buffers[SP__B_BINS + k]);
    }
    gl->BindTexture(GL_TEXTURE_BUFFER, 0);
    rc->particles = particles;
    rc->tiles = tiles;
    rc->entries = entries;
    return sp__gl_check(ctx, "compute render buffers");
}

static char *sp__defines(char *out, size_t n, int format, int mode)
{
    static const char *fmt[3] = {"rgba32f", "rgba16f", "rgba8"};
    snprintf(out, n, "#define SP_TILE_W %d\n#define SP_TILE_H %d\n#define SP_TARGET_FORMAT %s\n#define SP_MODE %d\n",
             SP__TILE_W, SP__TILE_H, fmt[format], mode);
    return out;
}

/* mode: camera.mode, 0..2 (sp__check_camera) */
static sp_result sp__render_programs(sp_surface *s, int format, int mode)
{
    sp_context *ctx = s->ctx;
    if (!s->render_cs) {
        struct sp__render_cs *rc = calloc(1, sizeof *rc);
        if (!rc) return sp__fail(SP_ERR_OUT_OF_MEMORY, "compute render: out of memory");
        rc->cs.ctx = ctx;
        s->render_cs = rc;
        SP_TRY(sp__cs_load(ctx, &rc->cs.gl, sp__file));
    }
    struct sp__render_cs *rc = s->render_cs;
    if (!rc->cs.gl.DispatchCompute)
        return sp__fail(SP_ERR_LIMIT, "%s: entry points missing (an earlier load failed)", sp__file);
    char d[200];
    if (!rc->cs.stage[mode]) {
        SP_TRY(sp__cs_program(ctx, sp__file, 0, sp__defines(d, sizeof d, 0, mode), &rc->cs.stage[mode]));
        s->stats.program_builds++;
    }
    if (!rc->resolve[format]) {
        SP_TRY(sp__cs_program(ctx, sp__file, 1, sp__defines(d, sizeof d, format, 0), &rc->resolve[format]));
        s->stats.program_builds++;
    }
    return sp__gl_check(ctx, sp__file);
}

static void sp__barrier_and_time(struct sp__render_cs *rc, GLbitfield bits, int timing, double *t0, double *ms)
{
    rc->cs.gl.MemoryBarrier(bits);
    if (!timing) return;
    rc->cs.ctx->gl.Finish();
    double t1 = sp__now_ms();
    *ms += t1 - *t0;
    *t0 = t1;
}

sp_result sp__render_compute(sp_surface *s, const sp_camera *c, sp_texture *target)
{
    sp_context *ctx = s->ctx;
    SP_TRY(sp__compute_require(ctx, "camera.rasteriser = 1 (compute)"));
    if (target->format < 0 || target->format > 2)
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "target format %d: not an sp_format", target->format);
    SP_TRY(sp__render_programs(s, target->format, c->mode));
    struct sp__render_cs *rc = s->render_cs;
    sp__cs *cs = &rc->cs;
    sp_gl *gl = &ctx->gl;
    double t0 = sp__now_ms(), tstage = t0;
    int tiles_x = (target->width + SP__TILE_W - 1) / SP__TILE_W;
    int tiles_y = (target->height + SP__TILE_H - 1) / SP__TILE_H;
    int tiles = tiles_x * tiles_y, count = s->desc.particle_count;
    SP_TRY(sp__render_buffers(rc, count, tiles));

    float view[16], proj[16];
    double aspect = (double)target->width / target->height;
    sp__view_matrix(c, view);
    sp__projection_matrix(c, aspect, proj);
    double l[3] = {c->light_dir[0], c->light_dir[1], c->light_dir[2]};
    sp__normalize(l);
    float lf[3] = {(float)l[0], (float)l[1], (float)l[2]};
    float bg[4] = {c->background[0], c->background[1], c->background[2], 0.0f};
    float maxps = ctx->info.max_point_size;
    GLuint all[2] = {cs->stage[c->mode], rc->resolve[target->format]};
    for (int k = 0; k < 2; ++k) {
        GLuint p = all[k];
        sp__cs_set_int2(cs, p, "u_target_size", target->width, target->height);
        sp__cs_set_int(cs, p, "u_tiles_x", tiles_x);
        sp__cs_set_int(cs, p, "u_count", count);
        GLint loc = gl->GetUniformLocation(p, "u_bin_capacity");
        if (loc >= 0) cs->gl.Uniform1ui(loc, rc->capacity);
    }
    GLuint p = all[0];
    sp__cs_set_int2(cs, p, "u_state_size", s->width, s->height);
    sp__cs_set_mat4(cs, p, "u_view", view);
    sp__cs_set_mat4(cs, p, "u_projection", proj);
    sp__cs_set_float(cs, p, "u_sprite_radius", 1, &c->sprite_radius);
    sp__cs_set_float(cs, p, "u_max_point_size", 1, &maxps);
    sp__cs_set_float(cs, p, "u_eye", 3, c->eye);
    sp__cs_set_float(cs, p, "u_light_dir", 3, lf);
    sp__cs_set_float(cs, p, "u_colour", 3, c->colour);
    sp__cs_set_float(cs, p, "u_threshold", 1, &s->desc.threshold);
    sp__cs_set_float(cs, p, "u_density_ref", 1, &c->density_ref);
    sp__cs_set_texture(cs, p, "u_position", 0, s->position[s->cur]);
    sp__cs_set_texture(cs, p, "u_normal", 1, s->normal);
    sp__cs_set_texture(cs, p, "u_velocity", 2, s->velocity);
    sp__cs_set_texture(cs, p, "u_repulsion", 3, s->repulsion);
    p = all[1];
    sp__cs_set_float(cs, p, "u_background", 4, bg);
    static const char *view_names[3] = {"u_bins", "u_disc", "u_colours"};
    for (int k = 0; k < 3; ++k) {
        sp__cs_set_int(cs, p, view_names[k], 4 + k);
        gl->ActiveTexture(GL_TEXTURE4 + k);
        gl->BindTexture(GL_TEXTURE_BUFFER, rc->views[k]);
    }
    gl->ActiveTexture(GL_TEXTURE0);
    static const int ssbo[3] = {SP__B_COUNT, SP__B_DISC, SP__B_COLOUR};   /* bindings 0, 1, 2 */
    for (int k = 0; k < 3; ++k) cs->gl.BindBufferBase(GL_SHADER_STORAGE_BUFFER, k, rc->buffers[ssbo[k]]);
    GLenum format = sp__cs_format(target->format);
    cs->gl.BindImageTexture(0, target->id, 0, GL_FALSE, 0, GL_WRITE_ONLY, format);
    static const GLuint zero = 0;
    gl->BindBuffer(GL_SHADER_STORAGE_BUFFER, rc->buffers[SP__B_COUNT]);
    cs->gl.ClearBufferData(GL_SHADER_STORAGE_BUFFER, GL_R32UI, GL_RED_INTEGER, GL_UNSIGNED_INT, &zero);
    gl->BindBuffer(GL_SHADER_STORAGE_BUFFER, 0);

    int timing = s->desc.timing;
    double *ms = s->stats.render_stage_ms;
    const GLuint groups = (GLuint)(count + SP_CS_GROUP_1D - 1) / SP_CS_GROUP_1D;
    cs->gl.BindImageTexture(1, rc->views[0], 0, GL_FALSE, 0, GL_WRITE_ONLY, GL_RGBA32UI);   /* the bins */
    gl->UseProgram(all[0]);                        /* set-up, colour, binning */
    if (groups > 0) cs->gl.DispatchCompute(groups, 1, 1);
    sp__barrier_and_time(rc, GL_SHADER_STORAGE_BARRIER_BIT | GL_TEXTURE_FETCH_BARRIER_BIT, timing, &tstage, &ms[0]);
    cs->gl.BindImageTexture(1, 0, 0, GL_FALSE, 0, GL_WRITE_ONLY, GL_RGBA32UI);
    /* the background first (timed with the resolve): a tile with no disc
     * (two thirds of them in the Table-1 view) then writes nothing */
    cs->gl.ClearTexImage(target->id, 0, GL_RGBA, GL_FLOAT, bg);
    gl->UseProgram(all[1]);                        /* resolve each tile */
    cs->gl.DispatchCompute((GLuint)tiles_x, (GLuint)tiles_y, 1);
    /* texture reads, draws and read-backs see the image */
    sp__barrier_and_time(rc, GL_TEXTURE_FETCH_BARRIER_BIT | GL_FRAMEBUFFER_BARRIER_BIT | GL_TEXTURE_UPDATE_BARRIER_BIT |
                                 GL_SHADER_IMAGE_ACCESS_BARRIER_BIT | GL_SHADER_STORAGE_BARRIER_BIT,
                         timing, &tstage, &ms[1]);

    sp__cs_unbind(cs, format, 3, 7, 4);
    s->stats.passes++;
    if (timing) {
        gl->Finish();
        s->stats.render_ms += sp__now_ms() - t0;
    }
    return sp__gl_check(ctx, "compute render");
}

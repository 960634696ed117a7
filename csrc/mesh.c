/* mesh.c - a triangle mesh drawn through the same camera as the surface
 * particles (splashsurf's marching-cubes surface beside ours).
 * Not part of the thesis' pipeline: a viewer for a peer's output, with its
 * own vertex and index buffers, framebuffer and depth buffer, so the GPGPU
 * draw path (draw.c) is untouched. Flat shading from the screen-space
 * derivatives of the world position (glsl/mesh.frag), lit as the sprites
 * are (sprite.frag) so the two images compare. */
#include "gl.h"

#include <stdlib.h>
#include <string.h>

struct sp_mesh {
    sp_context *ctx;
    GLuint vao, vbo, ebo, fbo, depth_rb;
    int depth_w, depth_h;
    int vertex_count, triangle_count;
    sp_program *prog;
};

sp_result sp_mesh_create(sp_context *ctx, const float *vertices, int vertex_count, const uint32_t *triangles,
                         int triangle_count, sp_mesh **out)
{
    SP_CHECK_PTR(ctx);
    SP_CHECK_PTR(vertices);
    SP_CHECK_PTR(triangles);
    SP_CHECK_PTR(out);
    *out = NULL;
    if (vertex_count < 3 || vertex_count >= SP_FLOAT_EXACT_INT * 4)
        return sp__fail(SP_ERR_OUT_OF_RANGE, "vertex_count = %d: must be in [3, %d)", vertex_count,
                        SP_FLOAT_EXACT_INT * 4);
    if (triangle_count < 1 || triangle_count > (1 << 28))
        return sp__fail(SP_ERR_OUT_OF_RANGE, "triangle_count = %d: must be in [1, %d]", triangle_count, 1 << 28);
    for (int i = 0; i < vertex_count; ++i)
        if (!sp__all_finite(vertices + 3 * (size_t)i, 3))
            return sp__fail(SP_ERR_INVALID_ARGUMENT, "vertices[%d] = (%g, %g, %g): must be finite", i,
                            vertices[3 * (size_t)i], vertices[3 * (size_t)i + 1], vertices[3 * (size_t)i + 2]);
    for (size_t k = 0; k < 3 * (size_t)triangle_count; ++k)
        if (triangles[k] >= (uint32_t)vertex_count)
            return sp__fail(SP_ERR_OUT_OF_RANGE, "triangles[%zu][%zu] = %u: must be < vertex_count = %d", k / 3,
                            k % 3, triangles[k], vertex_count);
    SP_TRY(sp__bind(ctx));
    sp_mesh *m = calloc(1, sizeof *m);
    if (!m) return sp__fail(SP_ERR_OUT_OF_MEMORY, "sp_mesh_create: out of memory");
    m->ctx = ctx;
    m->vertex_count = vertex_count;
    m->triangle_count = triangle_count;
    sp_result r = sp_program_create(ctx, "mesh.vert", "mesh.frag", NULL, &m->prog);
    if (r != SP_OK) {
        free(m);
        return r;
    }
    sp_gl *gl = &ctx->gl;
    gl->GenVertexArrays(1, &m->vao);
    gl->GenBuffers(1, &m->vbo);
    gl->GenBuffers(1, &m->ebo);
    gl->GenFramebuffers(1, &m->fbo);
    ctx->counts.vertex_arrays++;
    ctx->counts.buffers += 2;
    ctx->counts.framebuffers++;
    gl->BindVertexArray(m->vao);
    gl->BindBuffer(GL_ARRAY_BUFFER, m->vbo);
    gl->BufferData(GL_ARRAY_BUFFER, (GLsizeiptr)(3 * (size_t)vertex_count * sizeof(float)), vertices,
                   GL_STATIC_DRAW);
    gl->VertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, 3 * sizeof(float), (const void *)0);
    gl->EnableVertexAttribArray(0);
    gl->BindBuffer(GL_ELEMENT_ARRAY_BUFFER, m->ebo);
    gl->BufferData(GL_ELEMENT_ARRAY_BUFFER, (GLsizeiptr)(3 * (size_t)triangle_count * sizeof(uint32_t)),
                   triangles, GL_STATIC_DRAW);
    gl->BindVertexArray(ctx->vao);
    gl->BindBuffer(GL_ARRAY_BUFFER, 0);
    r = sp__gl_check(ctx, "sp_mesh_create");
    if (r != SP_OK) {
        sp_mesh_destroy(m);
        return r;
    }
    *out = m;
    return SP_OK;
}

void sp_mesh_destroy(sp_mesh *m)
{
    if (!m) return;
    sp_context *ctx = m->ctx;
    if (sp__bind(ctx) == SP_OK) {
        sp_gl *gl = &ctx->gl;
        gl->DeleteBuffers(1, &m->vbo);
        gl->DeleteBuffers(1, &m->ebo);
        gl->DeleteVertexArrays(1, &m->vao);
        gl->DeleteFramebuffers(1, &m->fbo);
        ctx->counts.buffers -= 2;
        ctx->counts.vertex_arrays--;
        ctx->counts.framebuffers--;
        if (m->depth_rb) {
            gl->DeleteRenderbuffers(1, &m->depth_rb);
            ctx->counts.buffers--;
        }
    }
    sp_program_destroy(m->prog);
    free(m);
}

sp_result sp_mesh_render(sp_mesh *m, const sp_camera *camera, sp_texture *target)
{
    SP_CHECK_PTR(m);
    SP_CHECK_PTR(camera);
    SP_CHECK_PTR(target);
    sp_context *ctx = m->ctx;
    if (target->ctx != ctx) return sp__fail(SP_ERR_INVALID_ARGUMENT, "target belongs to another context");
    SP_TRY(sp__bind(ctx));
    sp_camera c = *camera;
    sp_camera_defaults(&c);
    SP_TRY(sp__check_camera(&c));
    sp_gl *gl = &ctx->gl;
    int w = target->width, h = target->height;
    if (!m->depth_rb) {
        gl->GenRenderbuffers(1, &m->depth_rb);
        ctx->counts.buffers++;
    }
    if (m->depth_w != w || m->depth_h != h) {
        gl->BindRenderbuffer(GL_RENDERBUFFER, m->depth_rb);
        gl->RenderbufferStorage(GL_RENDERBUFFER, GL_DEPTH_COMPONENT24, w, h);
        gl->BindRenderbuffer(GL_RENDERBUFFER, 0);
        m->depth_w = w;
        m->depth_h = h;
    }
    gl->BindFramebuffer(GL_FRAMEBUFFER, m->fbo);
    gl->FramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_TEXTURE_2D, target->id, 0);
    gl->FramebufferRenderbuffer(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, m->depth_rb);
    GLenum buf = GL_COLOR_ATTACHMENT0;
    gl->DrawBuffers(1, &buf);
    GLenum st = gl->CheckFramebufferStatus(GL_FRAMEBUFFER);
    if (st != GL_FRAMEBUFFER_COMPLETE) {
        gl->BindFramebuffer(GL_FRAMEBUFFER, 0);
        return sp__fail(SP_ERR_FRAMEBUFFER, "sp_mesh_render: incomplete framebuffer (0x%04x)", st);
    }
    sp_program *p = m->prog;
    sp__camera_uniforms(p, &c, (double)w / h);
    gl->Viewport(0, 0, w, h);
    float bg[4] = {c.background[0], c.background[1], c.background[2], 0.0f};
    gl->ClearBufferfv(GL_COLOR, 0, bg);
    gl->Enable(GL_DEPTH_TEST);
    gl->DepthFunc(GL_LESS);
    gl->DepthMask(GL_TRUE);
    gl->ClearDepth(1.0);
    gl->Clear(GL_DEPTH_BUFFER_BIT);
    gl->Disable(GL_BLEND);
    gl->UseProgram(p->id);
    gl->BindVertexArray(m->vao);
    gl->DrawElements(GL_TRIANGLES, 3 * m->triangle_count, GL_UNSIGNED_INT, (const void *)0);
    gl->BindVertexArray(ctx->vao);
    gl->Disable(GL_DEPTH_TEST);
    gl->BindFramebuffer(GL_FRAMEBUFFER, 0);
    return sp__gl_check(ctx, "sp_mesh_render");
}

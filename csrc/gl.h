/* gl.h - the GL function table and the internal context struct, shared by
 * context.c, the backends and the GPU modules. Not installed. */
#ifndef SURFPART_GL_H
#define SURFPART_GL_H

#include "internal.h"

#define GL_GLEXT_PROTOTYPES 0
#include <GL/glcorearb.h>

#include "gl_funcs.h"

typedef struct sp_gl {
#define SP__GL_MEMBER(ret, name, args) ret(APIENTRYP name) args;
    SP_GL_FUNCS(SP__GL_MEMBER)
    SP_GL_FUNCS_OPTIONAL(SP__GL_MEMBER)
#undef SP__GL_MEMBER
} sp_gl;

/* One backend per file (context_egl.c, context_osmesa.c) behind this table
 * (the GLFW pattern). create() fills ctx->backend_data or writes why it
 * failed into `why`. */
typedef struct sp__backend {
    const char *name;
    int (*create)(sp_context *ctx, int debug, char *why, size_t why_size);
    int (*make_current)(sp_context *ctx);
    void *(*get_proc)(sp_context *ctx, const char *name);
    void (*destroy)(sp_context *ctx);
} sp__backend;

extern const sp__backend sp__backend_egl;
extern const sp__backend sp__backend_osmesa;

#define SP_MAX_TEXTURE_UNITS 16
/* Vertex attributes every program gets (bound by name before linking):
 * the Shader Model 3.0 replacements for gl_VertexID (docs/SM3_PROFILE.md). */
#define SP_ATTRIB_CORNER 0   /* in vec2 a_corner: fullscreen.vert */
#define SP_ATTRIB_INDEX 1    /* in float a_index: the particle index of a point */
#define SP_MAX_TARGETS 8

struct sp_context {
    const sp__backend *backend;
    int backend_id;
    void *backend_data;
    char platform[64];
    sp_gl gl;
    int debug;
    int req_version;       /* sp_context_desc.gl_version (0: the highest the backend gives) */
    int has_khr_debug;
    char glsl_dir[512];
    sp_context_info info;
    sp_object_counts counts;
    GLuint vao;            /* the one VAO core profile requires: attribute 0 the
                              fullscreen triangle, attribute 1 the point index */
    GLuint corner_vbo;     /* 3 vec2 corners of the triangle covering the target */
    GLuint index_vbo;      /* float 0, 1, ..., index_capacity - 1 (grown, never per draw) */
    int index_capacity;
    GLuint fbo;            /* reused for every draw */
    GLuint depth_rb;
    int depth_w, depth_h;
    /* every distinct program built, with what its draws did (sp_context_get_programs) */
    sp_program_record *records;
    int nrecords, caprecords;
    /* KHR_debug: the first error since the last check */
    int debug_error;
    char debug_message[1024];
    /* csrc/timer.c: the GL_TIME_ELAPSED query, made on first use */
    GLuint timer_query;
    int timer_active;
};

struct sp_texture {
    sp_context *ctx;
    GLuint id;
    int width, height, format;
};

struct sp_program {
    sp_context *ctx;
    GLuint id;
    char name[256];
    sp_texture *units[SP_MAX_TEXTURE_UNITS];
    int record;            /* index into ctx->records, -1 if not recorded */
};

/* The core versions (major * 10 + minor) a backend asks for, in order, for
 * sp_context_desc.gl_version `req` (0: 46, 45, 44, 43, 33); returns how many. */
#define SP_GL_VERSION_TRIES 5
int sp__gl_versions_to_try(int req, int out[SP_GL_VERSION_TRIES]);

/* shader.c: compiles one stage of `file` (includes expanded, the log's
 * source numbers mapped to file names) under `version` (NULL: "#version 330
 * core\n"), or SP_ERR_SHADER naming the file; and links a program with its
 * shaders attached, or deletes it and fails naming `what`. */
sp_result sp__shader_compile(sp_context *ctx, GLenum stage, const char *version, const char *file,
                             const char *defines, GLuint *out);
sp_result sp__program_link(sp_context *ctx, GLuint p, const char *what);

/* Makes ctx current if it is not (one context may be current per thread). */
sp_result sp__bind(sp_context *ctx);
/* Rows [0, rows) of an RGBA32F texture from `rgba` (width x rows x 4 floats),
 * without sp_texture_upload's finiteness scan: for arrays the library made
 * finite itself (the hash's table and pools, whose inputs sp_hash_build
 * checked). */
sp_result sp__texture_upload_rows(sp_texture *t, int rows, const float *rgba);
/* glGetError plus the KHR_debug record; SP_ERR_GL naming `where`. */
sp_result sp__gl_check(sp_context *ctx, const char *where);

#endif

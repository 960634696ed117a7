/*
 * surfpart.h - the public API of libsurfpart.
 *
 * A port of van Kooten (2006), "Particle-Based Fluid Visualisation on the
 * GPU", to OpenGL 3.3 core: SPH fluid atoms on the CPU (thesis section 2), a
 * spatial hash of the atoms in float-only arithmetic (3.6.2-3.6.3), and
 * surface particles simulated in fragment shaders over RGBA32F textures
 * (3.3-3.6.4).
 *
 * BUILD      `make` builds build/libsurfpart.so (-Wall -Wextra -Werror, -O2);
 *            `make asan` builds build-asan/libsurfpart.so with ASan+UBSan.
 * BACKENDS   EGL (primary: the device platform where a GPU is present, Mesa's
 *            surfaceless platform otherwise) and OSMesa. Both are opened at
 *            run time with dlopen, so a machine that lacks one still runs the
 *            other. Mesa 25.1 removed OSMesa: EGL is the path to rely on;
 *            OSMesa is kept because older Mesa (Debian 12's 22.3) ships it and
 *            it gives a second, independent software rasteriser to compare.
 *            SP_BACKEND_AUTO tries EGL, then OSMesa, and on failure reports
 *            what was tried and why each failed.
 * ERRORS     Every call returns an sp_result. SP_OK is 0. On failure the
 *            message is kept and sp_last_error() returns it (one buffer per
 *            thread, overwritten by the next failure). Nothing is printed and
 *            nothing aborts. In debug contexts (desc.debug = 1) a KHR_debug
 *            callback turns every GL error into SP_ERR_GL at the call that
 *            caused it; in release contexts each pass checks glGetError and
 *            names the pass.
 * HANDLES    Opaque pointers, created by sp_*_create and released by
 *            sp_*_destroy (NULL is accepted and ignored). GPU objects belong to
 *            the context they were created in and must be destroyed before it.
 * STRUCTS    Descriptor structs follow the "all-zero means default" rule: a
 *            zero field takes the thesis' value listed beside it. Call
 *            sp_*_desc_defaults() to see the resolved values.
 * THREADS    A context is used from one thread at a time. The library keeps
 *            no global state beyond the per-thread error buffer and the
 *            dlopen'ed backend libraries (reference counted).
 * NOT DONE   Windows, input, on-screen display; GL objects are not shared
 *            between contexts.
 */
#ifndef SURFPART_H
#define SURFPART_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#if defined(__GNUC__)
#define SP_API __attribute__((visibility("default")))
#else
#define SP_API
#endif

#define SP_VERSION_MAJOR 0
#define SP_VERSION_MINOR 1
#define SP_VERSION_PATCH 0

/* ---------------------------------------------------------------- errors */

/* X-macro: code, value, one-line meaning. The message table is generated
 * from this list (errors.c), and harness/_lib.py parses this header, so the
 * three never drift apart. */
#define SP_RESULT_LIST(X)                                                          \
    X(SP_OK, 0, "success")                                                         \
    X(SP_ERR_INVALID_ARGUMENT, 1, "an argument is NULL, NaN, negative or of the wrong kind") \
    X(SP_ERR_OUT_OF_RANGE, 2, "a number lies outside its documented bound")        \
    X(SP_ERR_BACKEND_UNAVAILABLE, 3, "no requested context backend could be started") \
    X(SP_ERR_GL, 4, "OpenGL reported an error")                                    \
    X(SP_ERR_SHADER, 5, "a shader failed to load, compile or link")               \
    X(SP_ERR_FRAMEBUFFER, 6, "a framebuffer is incomplete")                       \
    X(SP_ERR_OUT_OF_MEMORY, 7, "an allocation failed")                            \
    X(SP_ERR_IO, 8, "a file could not be read")                                   \
    X(SP_ERR_LIMIT, 9, "a size exceeds a GL limit such as GL_MAX_TEXTURE_SIZE")    \
    X(SP_ERR_STATE, 10, "the call is not valid in the object's current state")

typedef enum sp_result {
#define SP__ENUM(name, value, text) name = value,
    SP_RESULT_LIST(SP__ENUM)
#undef SP__ENUM
    SP_RESULT_COUNT
} sp_result;

/* The message of the last failure on this thread ("" if none). */
SP_API const char *sp_last_error(void);
/* The enum name of a result code, e.g. "SP_ERR_LIMIT". */
SP_API const char *sp_result_name(int result);
/* The one-line meaning of a result code. */
SP_API const char *sp_result_text(int result);
/* Clears the last error of this thread. */
SP_API void sp_clear_error(void);

/* (major << 16) | (minor << 8) | patch */
SP_API uint32_t sp_version(void);
SP_API const char *sp_version_string(void);

/* ---------------------------------------------------------------- context */

typedef enum sp_backend {
    SP_BACKEND_AUTO = 0,   /* EGL, then OSMesa */
    SP_BACKEND_EGL = 1,    /* EGL device platform, then Mesa surfaceless */
    SP_BACKEND_OSMESA = 2  /* libOSMesa (absent from Mesa >= 25.1) */
} sp_backend;

typedef struct sp_context_desc {
    int backend;            /* sp_backend; default AUTO */
    int debug;              /* 1: KHR_debug callback, every GL error reported */
    const char *glsl_dir;   /* folder of the .glsl/.vert/.frag files; NULL:
                               $SURFPART_GLSL_DIR, else the glsl/ folder
                               beside the library's build folder */
} sp_context_desc;

typedef struct sp_context_info {
    int backend;               /* the backend that was started */
    int debug;                 /* 1 if the KHR_debug callback is active */
    int max_texture_size;      /* GL_MAX_TEXTURE_SIZE */
    int max_draw_buffers;      /* GL_MAX_DRAW_BUFFERS */
    float max_point_size;      /* upper end of GL_POINT_SIZE_RANGE */
    char platform[64];         /* "egl-device", "egl-surfaceless", "osmesa" */
    char gl_version[128];
    char gl_renderer[128];
    char gl_vendor[128];
    char glsl_version[64];
    char glsl_dir[512];
} sp_context_info;

/* Live GL objects created through this library in one context (leak checks). */
typedef struct sp_object_counts {
    int textures;
    int framebuffers;
    int programs;
    int buffers;
    int vertex_arrays;
} sp_object_counts;

typedef struct sp_context sp_context;

SP_API sp_result sp_context_create(const sp_context_desc *desc, sp_context **out);
SP_API void sp_context_destroy(sp_context *ctx);
SP_API sp_result sp_context_get_info(sp_context *ctx, sp_context_info *out);
SP_API sp_result sp_context_get_object_counts(sp_context *ctx, sp_object_counts *out);
/* glFinish: the timing fence on renderers whose timer queries do not cover
 * rasterisation (llvmpipe). */
SP_API sp_result sp_context_finish(sp_context *ctx);
/* Checks glGetError and returns SP_ERR_GL naming `where` if one is pending. */
SP_API sp_result sp_context_check(sp_context *ctx, const char *where);

/* ---------------------------------------------------------------- textures */

typedef enum sp_format {
    SP_FORMAT_RGBA32F = 0,  /* the thesis' format; exact float readback */
    SP_FORMAT_RGBA16F = 1   /* a measured option, never the default */
} sp_format;

typedef struct sp_texture sp_texture;

/* A 2D float texture with nearest filtering and clamp-to-edge, usable as a
 * render target. width and height in [1, GL_MAX_TEXTURE_SIZE]. */
SP_API sp_result sp_texture_create(sp_context *ctx, int width, int height, int format,
                                   sp_texture **out);
SP_API void sp_texture_destroy(sp_texture *tex);
SP_API sp_result sp_texture_size(sp_texture *tex, int *width, int *height);
/* Uploads width*height RGBA float texels, row-major, row 0 first. */
SP_API sp_result sp_texture_upload(sp_texture *tex, const float *rgba, size_t count_floats);
/* Reads width*height*4 floats back. */
SP_API sp_result sp_texture_read(sp_texture *tex, float *rgba, size_t count_floats);
/* Fills every texel with one value. */
SP_API sp_result sp_texture_clear(sp_texture *tex, const float rgba[4]);

/* ---------------------------------------------------------------- programs */

typedef struct sp_program sp_program;

/* Loads vert_file and frag_file from the context's glsl_dir, resolving
 * #include "file.glsl" lines, prepends "#version 330 core" and `defines`
 * (may be NULL; lines like "#define X 1\n"). Compile and link errors name
 * the file and line (SP_ERR_SHADER). */
SP_API sp_result sp_program_create(sp_context *ctx, const char *vert_file,
                                   const char *frag_file, const char *defines,
                                   sp_program **out);
SP_API void sp_program_destroy(sp_program *prog);
/* Uniforms: a missing name (optimised away) is not an error. */
SP_API sp_result sp_program_set_float(sp_program *prog, const char *name, int components,
                                      const float *values);
SP_API sp_result sp_program_set_int(sp_program *prog, const char *name, int value);
SP_API sp_result sp_program_set_mat4(sp_program *prog, const char *name, const float *m16);
SP_API sp_result sp_program_set_texture(sp_program *prog, const char *name, int unit,
                                        sp_texture *tex);

typedef enum sp_primitive {
    SP_PRIMITIVE_FULLSCREEN = 0,  /* one quad over the whole target */
    SP_PRIMITIVE_POINTS = 1       /* `count` points, no attributes: the vertex
                                     shader reads gl_VertexID */
} sp_primitive;

typedef enum sp_blend {
    SP_BLEND_NONE = 0,
    SP_BLEND_ADD = 1              /* GL_ONE, GL_ONE: additive accumulation */
} sp_blend;

typedef struct sp_draw_desc {
    int primitive;          /* sp_primitive */
    int count;              /* points to draw (POINTS) */
    int blend;              /* sp_blend */
    int clear;              /* 1: clear the targets to clear_color first */
    float clear_color[4];
    int depth_test;         /* 1: a depth buffer, GL_LESS, cleared to 1 */
} sp_draw_desc;

/* Renders with `prog` into `targets` (1 to GL_MAX_DRAW_BUFFERS textures of
 * equal size, fragment outputs 0..n-1) through a framebuffer object. */
SP_API sp_result sp_draw(sp_context *ctx, sp_program *prog, sp_texture **targets,
                         int target_count, const sp_draw_desc *desc);

/* ---------------------------------------------------------------- atoms (section 2) */

/* Effects acting on the atoms; each is computed only when its bit is set. */
typedef enum sp_atom_effect {
    SP_ATOMS_SPH = 1 << 0,      /* pressure (Eq 16) and viscosity (Eq 17) */
    SP_ATOMS_GRAVITY = 1 << 1,  /* constant acceleration `gravity` */
    SP_ATOMS_WALLS = 1 << 2,    /* penalty walls of the box [box_min, box_max] */
    SP_ATOMS_BULLET = 1 << 3    /* a sphere moving through the fluid */
} sp_atom_effect;

typedef enum sp_integrator {
    SP_INTEGRATOR_EULER = 0,          /* Eq 22: x += v dt with the old v */
    SP_INTEGRATOR_SEMI_IMPLICIT = 1   /* x += v dt with the new v */
} sp_integrator;

typedef struct sp_atoms_desc {
    int count;                /* atoms, [1, 2^24) */
    unsigned effects;         /* sp_atom_effect bits; 0: no forces at all */
    float kernel_radius;      /* h of the simulation, default 7 (3.7.1) */
    float rest_density;       /* rho0, default 0.05 (3.7.1) */
    float mass;               /* per atom, default 8.3 (DEVIATIONS N-ATOMS-1) */
    float stiffness;          /* k of Eq 4, default 20 */
    float viscosity;          /* mu of Eq 6, default 0.5 */
    float dt;                 /* time step, default 0.05; > max_dt is rejected */
    int integrator;           /* sp_integrator, default EULER */
    float gravity[3];         /* used with SP_ATOMS_GRAVITY; default (0,-9.8,0) if all 0 */
    float box_min[3], box_max[3]; /* walls; required with SP_ATOMS_WALLS */
    float wall_stiffness;     /* default 50 */
    float bullet_position[3]; /* bullet centre at t = 0 */
    float bullet_velocity[3];
    float bullet_radius;      /* default 2 */
    float max_speed;          /* atom speeds are clamped to this, default 100 */
} sp_atoms_desc;

typedef struct sp_atoms sp_atoms;

SP_API void sp_atoms_desc_defaults(sp_atoms_desc *desc);
/* positions: count*3 floats; velocities: count*3 floats or NULL (zero). */
SP_API sp_result sp_atoms_create(const sp_atoms_desc *desc, const float *positions,
                                 const float *velocities, sp_atoms **out);
SP_API void sp_atoms_destroy(sp_atoms *atoms);
SP_API sp_result sp_atoms_step(sp_atoms *atoms, int steps);
/* Any output pointer may be NULL. count*3, count*3, count floats. */
SP_API sp_result sp_atoms_get(sp_atoms *atoms, float *positions, float *velocities,
                              float *densities);
SP_API sp_result sp_atoms_set(sp_atoms *atoms, const float *positions, const float *velocities);
/* The SPH force density of Eq 16 + 17 (no external forces) on every atom,
 * count*3 floats, for the symmetry test. */
SP_API sp_result sp_atoms_sph_forces(sp_atoms *atoms, float *forces);
/* The largest time step accepted for this desc (CFL-like bound). */
SP_API float sp_atoms_max_dt(const sp_atoms_desc *desc);

/* ---------------------------------------------------------------- spatial hash (3.6.2-3.6.3) */

typedef enum sp_hash_method {
    SP_HASH_A = 0,         /* atom added to every cell of its bounding box */
    SP_HASH_A_CULLED = 1,  /* ... only to cells its sphere intersects (Table 3) */
    SP_HASH_B = 2          /* added once; query the 8 corner cells (Table 4) */
} sp_hash_method;

#define SP_HASH_P1 11113.0f
#define SP_HASH_P2 12979.0f
#define SP_HASH_P3 13513.0f

typedef struct sp_hash_desc {
    int method;            /* sp_hash_method */
    int hash_size;         /* buckets h, [1, 2^24); default 6067 */
    float cell_size;       /* s of Eq 52, > 0; default 1.5 (method B: 2 radius) */
    float offset;          /* c of Eq 52, default 0 */
    float radius;          /* influence radius of the visualisation, default 3 */
    int texture_width;     /* width of the table and pool textures; default
                              and upper bound: the caller's GL_MAX_TEXTURE_SIZE
                              (4096 when 0 and no context is known) */
    int max_texture_size;  /* the limit the pool must fit, default 16384 */
} sp_hash_desc;

typedef struct sp_hash_stats {
    int64_t added_elements;
    int64_t unique_grid_cells;
    int64_t nonempty_buckets;
    double collision_pct;            /* 100 (1 - nonempty / unique), Table 1 */
    double avg_elts_nonempty_grid;   /* added / unique */
    double avg_elts_nonempty_hash;   /* added / nonempty */
    double build_ms;                 /* CPU construction time */
    int64_t bytes;                   /* table + both pools, as uploaded */
    int table_width, table_height;   /* texels */
    int pool_width, pool_height;     /* texels */
    int atom_count;
} sp_hash_stats;

typedef struct sp_hash sp_hash;

SP_API void sp_hash_desc_defaults(sp_hash_desc *desc);
SP_API sp_result sp_hash_create(const sp_hash_desc *desc, sp_hash **out);
SP_API void sp_hash_destroy(sp_hash *hash);
/* Builds the cell table and attribute pools (O(n_b + n_a), Theorem 2).
 * velocities may be NULL (zero). */
SP_API sp_result sp_hash_build(sp_hash *hash, const float *positions, const float *velocities,
                               int count);
SP_API sp_result sp_hash_get_stats(sp_hash *hash, sp_hash_stats *out);
/* The texel arrays as they are uploaded: table (table_width*table_height*4:
 * offset, count, 0, 0), position pool (xyz, atom index) and velocity pool
 * (xyz, 0), pool_width*pool_height*4 each. Any pointer may be NULL. */
SP_API sp_result sp_hash_get_textures(sp_hash *hash, float *table, float *position_pool,
                                      float *velocity_pool);
/* The atom indices a particle at `point` reads (its bucket for method A, the
 * 8 corner buckets for B, duplicates kept). Writes at most `capacity`, sets
 * *found to the full number. */
SP_API sp_result sp_hash_query(sp_hash *hash, const float point[3], int32_t *indices,
                               int capacity, int *found);
/* Eq 52-53 in float arithmetic, the same operations as glsl/hash.glsl:
 * out[i] = H(points[3i..3i+2]) in [0, hash_size). */
SP_API sp_result sp_hash_indices(const float *points, int count, float cell_size, float offset,
                                 int hash_size, float *out);

#ifdef __cplusplus
}
#endif
#endif /* SURFPART_H */

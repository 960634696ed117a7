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
 *            sp_*_desc_defaults() to see the resolved values. Where zero is
 *            also a meaningful value (damping 0 is Eq 47 exactly), the
 *            struct's `zero_is_value` bits say which fields hold a real 0.
 * BOUNDS     Every number of a descriptor has its bounds in one table
 *            (sp_param_*, csrc/params.c): the library checks against it
 *            and the Python scene schema reads it, defaults included.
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
 * from this list (errors.c), and harness/surfpart/_lib.py parses this header, so the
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

/* ---------------------------------------------------------------- parameters */

/* One row per number a descriptor holds (csrc/params.c). A set value must
 * lie within [min, max] (an open end excludes the bound; +-HUGE_VAL: no
 * bound); checks across fields and against the GL context are named in
 * `doc`. default_value is what an all-zero descriptor resolves to. */
typedef enum sp_param_type {
    SP_PARAM_INT = 0,
    SP_PARAM_FLOAT = 1,
    SP_PARAM_UINT = 2,     /* uint32_t */
    SP_PARAM_FLOAT3 = 3    /* float[3]; the bounds hold for each component */
} sp_param_type;

typedef struct sp_param_info {
    const char *desc;          /* "sp_atoms_desc", "sp_hash_desc", "sp_surface_desc",
                                  "sp_neighbours_desc" or "sp_camera" */
    const char *name;          /* the field */
    int type;                  /* sp_param_type */
    double min, max;
    int min_open, max_open;    /* 1: the bound itself is excluded */
    double default_value[3];   /* [0] for scalars */
    int derived;               /* 1: the default depends on other fields (see doc) */
    unsigned zero_bit;         /* nonzero: the struct's zero_is_value bit that makes 0 a value */
    const char *doc;           /* meaning, thesis reference, the checks beyond [min, max] */
} sp_param_info;

SP_API int sp_param_count(void);
/* NULL outside [0, sp_param_count()). */
SP_API const sp_param_info *sp_param_at(int index);
/* NULL when the struct or field is unknown. */
SP_API const sp_param_info *sp_param_find(const char *desc, const char *name);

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
    int gl_version;         /* the core version asked for, major * 10 + minor: 0 (default) the
                               highest the backend gives (4.6, 4.5, 4.4, 4.3, then 3.3 are
                               tried); 33 a 3.3 context whose compute options are refused
                               (sp_context_info.compute = 0, even where the driver returns
                               more); 43..46 at least that version, else the backend fails.
                               The faithful path's shaders are #version 330 core in any of
                               them. */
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
    int loop_budget;           /* loop iterations one shader invocation may run in all, 0 when
                                  no limit is known: 65535 on llvmpipe and softpipe (gallivm's
                                  loop limiter); sp_surface_set_hash refuses a hash whose
                                  buckets could need more (HARD_CASES BUG-LOOP-LIMIT) */
    int gl_version_number;     /* GL_MAJOR_VERSION * 10 + GL_MINOR_VERSION (capped at the request) */
    int compute;               /* 1: GL 4.3 compute shaders, SSBOs and image stores: the compute
                                  options (csrc/compute*.c) may run; 0: they are refused */
    int int64_atomics;         /* 1: GL_ARB_gpu_shader_int64 + GL_NV_shader_atomic_int64 (64-bit
                                  atomicMin on SSBOs): the one-pass 64-bit key of the compute pass 1 */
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
/* GL_TIME_ELAPSED around the GL work between begin and end: the
 * clock for a pass on a hardware GPU. On llvmpipe it misses the deferred
 * rasterisation (use sp_context_finish and a CPU clock there). One timer per
 * context: begin while one runs, or end without one, is SP_ERR_STATE. end
 * waits for the result and writes milliseconds. */
SP_API sp_result sp_context_timer_begin(sp_context *ctx);
SP_API sp_result sp_context_timer_end(sp_context *ctx, double *ms);
/* Checks glGetError and returns SP_ERR_GL naming `where` if one is pending. */
SP_API sp_result sp_context_check(sp_context *ctx, const char *where);

/* ---------------------------------------------------------------- textures */

typedef enum sp_format {
    SP_FORMAT_RGBA32F = 0,  /* the thesis' format; exact float readback */
    SP_FORMAT_RGBA16F = 1,  /* a measured option, never the default for state textures: those
                               are read in the vertex stage too, and a GeForce 6 fetched 32-bit
                               float textures only there (outside the Shader Model 3.0 profile);
                               the default blend target of pass 2 (sp_neighbours_desc) */
    SP_FORMAT_RGBA8 = 2     /* 8-bit unsigned normalised: a display target only (the
                               render's candidate target, bench render); read back as floats in
                               [0, 1] in steps of 1/255; never a state or data texture */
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
/* The exact text sp_program_create compiles for `file` with `defines` (the
 * same for either stage): "#version 330 core", the defines, then the file
 * with every #include expanded once; each file's text starts with
 * "#line 1 N // name", so a compile log or a checker can name the file.
 * length (may be NULL): the text's strlen. out may be NULL with size 0 to
 * ask for the length; SP_ERR_LIMIT when size cannot hold it and the NUL. */
SP_API sp_result sp_shader_source(sp_context *ctx, const char *file, const char *defines, char *out,
                                  size_t size, size_t *length);

/* What the context recorded of one distinct (vert, frag, defines) program
 * and of its draws: the checker of docs/SM3_PROFILE.md reads the sources and
 * the draw state of every program a run built. */
typedef struct sp_program_record {
    char vert[64];
    char frag[64];
    char defines[1024];
    int builds;                /* sp_program_create calls with these three */
    int draws;
    int max_targets;           /* most render targets one draw wrote (SM 3.0: 4) */
    int blend_fp32;            /* draws that blended into an RGBA32F target (SM 3.0 blended FP16) */
    int points_fp16_textures;  /* points draws with a non-RGBA32F texture bound (GeForce 6 vertex
                                  texture fetch read 32-bit float formats only) */
} sp_program_record;

/* Copies up to `capacity` records, in the order first built; *count gets
 * how many there are. */
SP_API sp_result sp_context_get_programs(sp_context *ctx, sp_program_record *out, int capacity,
                                         int *count);
/* Uniforms: a missing name (optimised away) is not an error. */
SP_API sp_result sp_program_set_float(sp_program *prog, const char *name, int components,
                                      const float *values);
SP_API sp_result sp_program_set_int(sp_program *prog, const char *name, int value);
SP_API sp_result sp_program_set_mat4(sp_program *prog, const char *name, const float *m16);
SP_API sp_result sp_program_set_texture(sp_program *prog, const char *name, int unit,
                                        sp_texture *tex);

typedef enum sp_primitive {
    SP_PRIMITIVE_FULLSCREEN = 0,  /* one triangle over the whole target; the vertex
                                     shader reads its corner from `in vec2 a_corner` */
    SP_PRIMITIVE_POINTS = 1       /* `count` points (at most 2^24); the vertex shader reads
                                     the point's number 0 .. count - 1 from `in float
                                     a_index` (a buffer the context keeps: Shader Model
                                     3.0 had no gl_VertexID, docs/SM3_PROFILE.md) */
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
    float mass;               /* per atom, default 1.75 (DEVIATIONS N-ATOMS-1) */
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
    int threads;              /* CPU threads of the density and force sums, [0, 64];
                                 0 (default): the machine's online cores. At most 8
                                 run; the results are the same bit for bit */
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
/* The largest time step accepted for this desc (CFL-like bound):
 * min(0.4 h / sqrt(k), 0.125 h^2 rho0 / mu), speed of sound sqrt(k) of
 * Eq 4 and the explicit viscous limit; 0.6125 with the defaults. */
SP_API float sp_atoms_max_dt(const sp_atoms_desc *desc);

/* The work of the uniform-grid neighbour search (csrc/atoms_grid.c), summed
 * over every evaluation of Eq 14 (each step, and each sp_atoms_get of the
 * densities): the search is linear in the atoms when pairs_tested per atom
 * stays constant at a fixed density. */
typedef struct sp_atoms_stats {
    int64_t density_evaluations;
    int64_t pairs_tested;      /* candidate pairs the grid handed out, self included */
    int64_t pairs_within_h;    /* of those, closer than the kernel radius */
} sp_atoms_stats;

SP_API sp_result sp_atoms_get_stats(sp_atoms *atoms, sp_atoms_stats *out);

/* ---------------------------------------------------------------- spatial hash (3.6.2-3.6.3) */

typedef enum sp_hash_method {
    SP_HASH_A = 0,         /* atom added to every cell of its bounding box */
    SP_HASH_A_CULLED = 1,  /* ... only to cells its sphere intersects (Table 3) */
    SP_HASH_B = 2          /* added once; query the 8 corner cells (Table 4) */
} sp_hash_method;

/* The arithmetic of Eq 53 (cell -> bucket). FLOAT is the thesis' and the
 * default: float operations only, as Shader Model 3.0 could (exact inside
 * the range of csrc/hash.c's contract). UINT32 is a modern option beside it,
 * for measuring (bench accuracy): (uint(Bx) p1 + uint(By) p2 + uint(Bz) p3)
 * mod h in 32-bit unsigned arithmetic that wraps mod 2^32 (GLSL 3.30 uint),
 * B converted through int32 (two's complement). It is a different hash
 * function, not the same one computed otherwise: outside the float
 * contract, and for negative cells, its buckets differ from FLOAT's. It is
 * exact for every cell sp_hash_build accepts (|B| < 2^24) and needs no
 * contract. The cell key of the collision filter (N-HASH-3) stays the
 * float sum in both. DEVIATIONS N-HASH-UINT. */
typedef enum sp_hash_function {
    SP_HASH_FUNCTION_FLOAT = 0,
    SP_HASH_FUNCTION_UINT32 = 1
} sp_hash_function;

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
    int hash_function;     /* sp_hash_function of Eq 53, default 0 (FLOAT) */
    int threads;           /* CPU threads of sp_hash_build, [0, 64]; 0 (default):
                              the machine's online cores. At most 8 run; the
                              hash is the same bit for bit at any number */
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
    int64_t max_bucket_elements;     /* the largest bucket: the longest loop of a lookup */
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
 * (xyz, cell key Bx p1 + By p2 + Bz p3 of the cell the entry was added for),
 * pool_width*pool_height*4 each. Any pointer may be NULL. */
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
/* Eq 52-53 with the cell size, offset, hash size and hash_function of
 * `desc` (defaults applied; method, radius and the texture fields are not
 * used): out[i] in [0, hash_size), what glsl/hash.glsl computes when
 * compiled with SP_HASH_FUNCTION = desc->hash_function. */
SP_API sp_result sp_hash_buckets(const sp_hash_desc *desc, const float *points, int count, float *out);

/* ------------------------------------------------------------------ field grid (CPU) */

/* F of Eq 43 on the sizing grid (surfpart.sizing.field_grid prepares the
 * arrays): adds each atom's c W (Eq 19 poly6, kernel 0; spiky, kernel 1; K the
 * kernel's constant) to the voxels base + offset within h, per chunk of `per`
 * atoms, with the same float64 operations in the same order as the NumPy form
 * (csrc/field_grid.c), so F is the same bit for bit. atoms, base: count x 3;
 * Of: 3 x offsets (2 s O, axis-major); o2, o_flat: per offset; F: voxels
 * doubles, added to. */
SP_API sp_result sp_field_grid(const double *atoms, const int64_t *base, int count, const double *lo, double s,
                               const double *Of, const double *o2, const int64_t *o_flat, int offsets,
                               const int64_t *strides, int per, int kernel, double h, double K, double c,
                               double *F, int64_t voxels);

/* The maximal Poisson-disk subset of the mesh seeds (surfpart.seeding,
 * csrc/poisson.c): visits points (count x 3 doubles) in `order` (a
 * permutation of [0, count)) and sets keep[i] = 1 when no point kept before
 * lies within rho (squared distance <= rho^2), else 0: the greedy maximal
 * independent set, which is the answer of Luby's rounds with priorities in
 * that order. */
SP_API sp_result sp_poisson_greedy(const double *points, int count, const int64_t *order, double rho,
                                   uint8_t *keep);


/* ---------------------------------------------------------------- surface particles (3.3-3.5) */

typedef enum sp_kernel {
    SP_KERNEL_POLY6 = 0,   /* Eq 19, the default kernel of F (Eq 43) */
    SP_KERNEL_SPIKY = 1    /* Example 1 / Eq 20 */
} sp_kernel;

/* Particle status: the w channel of the position texture is
 * status + 4 * (consecutive steps off the surface). */
typedef enum sp_particle_status {
    SP_STATUS_OK = 0,          /* Eq 36 applied */
    SP_STATUS_LOST = 1,        /* no atom within h: F = 0, particle kept in place */
    SP_STATUS_DEGENERATE = 2,  /* F^x . F^x below eps: velocity = P, no correction */
    SP_STATUS_CLIPPED = 3      /* the correction was shortened to max_step */
} sp_particle_status;

/* sp_surface_desc.zero_is_value bits */
#define SP_SURFACE_ZERO_FEEDBACK (1u << 0)   /* feedback 0: no drift correction (Eq 33 off) */

typedef struct sp_surface_desc {
    int particle_count;      /* [1, 2^24), default 65536 (3.7.2) */
    float radius;            /* h of Eq 43, default 3.0 (3.7.1, Figure 22), in [1e-3, 1e4] */
    float scale;             /* c of Eq 43, default 1 / W(0, h): a lone atom peaks at F = 1;
                                c W(0, h) must lie in [1e-6, 1e6] */
    float threshold;         /* T of Eq 24, default 0.05 */
    float feedback;          /* phi of Eq 33, default 8 per second */
    float dt;                /* time step, default 0.05 */
    float max_step;          /* bound on the Eq 36 correction per step, default 0.5 units */
    float eps_grad;          /* |F^x| below eps_grad * scale * W(0, h) / radius is degenerate;
                                default 1e-6, in [1e-12, 1] */
    int kernel;              /* sp_kernel, default POLY6 */
    int no_environment;      /* 1: P_env off (P = P_repulsion only, Figure 12) */
    int format;              /* sp_format of the state textures, default RGBA32F */
    int no_collision_filter; /* 1: read colliding cells' atoms as the thesis did */
    int timing;              /* 1: glFinish around each pass, times in the stats */
    int hash_method;         /* sp_hash_method the uploaded hash was built with */
    int reseed_lost;         /* 1: a lost particle is placed at a random point inside a random
                                atom's sphere (status stays 1 for that step) */
    uint32_t seed;           /* of the GPU re-seeding draws, default 1 */
    int trap_steps;          /* with reseed_lost: a particle off the surface (|F - T| / T >
                                trap_residual) this many steps in a row is re-seeded too; default 40 */
    float trap_residual;     /* default 0.01 */
    int hash_function;       /* sp_hash_function the uploaded hash was built with (the
                                constraint shader is compiled for one), default 0 (FLOAT) */
    int atoms_at_rest;       /* 1: the uploaded atoms rest during the steps (they jump once a
                                frame, as a played file sequence does): Eq 36 without its
                                F^q q' term, P_env still advects along the surface (see
                                DEVIATIONS N-SEQ-VELOCITY); 0 (default): the thesis' Eq 36 */
    unsigned zero_is_value;  /* SP_SURFACE_ZERO_* bits: those fields hold a real 0 */
} sp_surface_desc;

typedef struct sp_surface_stats {
    int64_t steps;
    int64_t draw_calls;
    int64_t passes;
    int64_t bytes_uploaded;
    int64_t bytes_read_back;
    int64_t hash_uploads;
    int64_t program_builds;
    double constraint_ms;    /* with desc.timing: glFinish-fenced wall time, summed */
    double render_ms;
    double upload_ms;
    int state_width, state_height;
    double render_stage_ms[2];/* rasteriser = compute, with timing: the set-up + binning and the
                                 tile resolve dispatches (glFinish-fenced), summed */
} sp_surface_stats;

/* sp_camera.zero_is_value bits */
#define SP_CAMERA_ZERO_BACKGROUND (1u << 0)  /* background (0, 0, 0): black */
#define SP_CAMERA_ZERO_COLOUR (1u << 1)      /* colour (0, 0, 0): black discs */

typedef struct sp_camera {
    float eye[3];
    float target[3];
    float up[3];             /* default (0, 1, 0) */
    float fov_y_degrees;     /* default 40 */
    float near_plane;        /* default 0.1 */
    float far_plane;         /* default 1000 */
    float sprite_radius;     /* world units, default 0.35 */
    int mode;                /* 0 shaded discs, 1 residual |F - T| / T diagnostic,
                                2 particle density sigma (Eq 45; Figure 36), blue 0 .. red density_ref */
    float background[3];     /* default (1, 1, 1) */
    float colour[3];         /* default (0.25, 0.45, 0.85) */
    float light_dir[3];      /* towards the light, default (0.4, 0.7, 0.6) */
    float density_ref;       /* mode 2: the density shown as red, default 1 */
    unsigned zero_is_value;  /* SP_CAMERA_ZERO_* bits: those fields hold a real 0 */
    int rasteriser;          /* sp_rasteriser: 0 point sprites (the faithful default), 1 compute
                                rasterisation (GL 4.3; outside the SM 3.0 profile, N-COMPUTE-RENDER) */
} sp_camera;

/* sp_camera.rasteriser: how the display render draws the discs */
typedef enum sp_rasteriser {
    SP_RASTER_SPRITES = 0,   /* one point sprite per particle (glsl/sprite.*), inside the profile */
    SP_RASTER_COMPUTE = 1    /* compute: the discs binned into screen tiles, each tile resolved
                                in registers (front-most 24-bit depth, then the lowest index;
                                glsl/raster_tiled.comp, docs/COMPUTE.md); needs GL 4.3
                                (sp_context_info.compute), else sp_surface_render fails with
                                SP_ERR_LIMIT naming camera.rasteriser */
} sp_rasteriser;

typedef struct sp_surface sp_surface;

SP_API void sp_surface_desc_defaults(sp_surface_desc *desc);
SP_API sp_result sp_surface_create(sp_context *ctx, const sp_surface_desc *desc, sp_surface **out);
SP_API void sp_surface_destroy(sp_surface *s);
SP_API sp_result sp_surface_get_desc(sp_surface *s, sp_surface_desc *out);
/* Uploads the hash cell table and both attribute pools (3.6.3). Call it
 * when the atoms changed; textures are reused while their size fits. The
 * hash's method and hash_function must equal the desc's, and its radius be
 * at least the surface radius h (SP_ERR_INVALID_ARGUMENT naming both: a
 * smaller one would drop atoms from F). SP_ERR_LIMIT when
 * the renderer has a loop budget (sp_context_info.loop_budget) and the
 * largest bucket could need more: (8 for method B, else 1) x (2 with an
 * approximation, else 1) x max_bucket_elements + 64 > loop_budget. */
SP_API sp_result sp_surface_set_hash(sp_surface *s, sp_hash *hash);
/* Places every particle at a random point inside a random atom's sphere of
 * radius h (seeded xorshift, reproducible), P_repulsion = 0. */
SP_API sp_result sp_surface_seed(sp_surface *s, const float *atom_positions, int atom_count,
                                 uint32_t seed);
/* `steps` constraint passes (Eq 36). */
SP_API sp_result sp_surface_step(sp_surface *s, int steps);
/* count*4 floats each (position+status, velocity+F, normal+|F^x|,
 * P_repulsion); any pointer may be NULL. */
SP_API sp_result sp_surface_read(sp_surface *s, float *positions, float *velocities, float *normals,
                                 float *repulsion);
/* Sets positions (count*4, w ignored) and optionally P_repulsion (count*4). */
SP_API sp_result sp_surface_write(sp_surface *s, const float *positions, const float *repulsion);
/* Point sprites into `target` (RGBA32F; colour in rgb, 1 in alpha where a
 * particle is). */
SP_API sp_result sp_surface_render(sp_surface *s, const sp_camera *camera, sp_texture *target);
SP_API void sp_camera_defaults(sp_camera *camera);
SP_API sp_result sp_surface_get_stats(sp_surface *s, sp_surface_stats *out);
SP_API sp_result sp_surface_reset_stats(sp_surface *s);
/* The state textures, for the distribution passes and benchmarks (owned by
 * the surface; valid until the next step): 0 position, 1 velocity,
 * 2 normal, 3 repulsion. */
SP_API sp_texture *sp_surface_texture(sp_surface *s, int which);

/* ---------------------------------------------------------------- particle distribution (3.3.2-3.3.3, 3.6.4) */

/* sp_neighbours_desc.zero_is_value bits */
#define SP_NEIGHBOURS_ZERO_DAMPING (1u << 0)  /* damping 0: Eq 47 exactly */

/* sp_neighbours_desc.search: how pass 2 finds the pairs */
typedef enum sp_neighbour_search {
    SP_SEARCH_SCATTER = 0,   /* 3.6.4 as printed: a point sprite per base particle adds its Eq 45-46
                                terms to the particle stored at each pixel of its disc (additive
                                blending), then each particle reads its sums back for Eq 47 */
    SP_SEARCH_GATHER = 1     /* each particle reads the pass-1 pixels its disc of radius h' covers,
                                sums Eq 45-46 over the particles stored there and integrates Eq 47
                                in the same fullscreen pass: no blending, no pass-2 target, no
                                read-back lookup (DEVIATIONS N-NEIGH-GATHER; inside the Shader
                                Model 3.0 profile) */
} sp_neighbour_search;

typedef struct sp_neighbours_desc {
    int resolution;          /* the position image is resolution^2, [16, GL_MAX_TEXTURE_SIZE], default 512 */
    float radius;            /* h' of Eq 45-46, default 0.7 (2 x the default sprite radius) */
    float strength;          /* c of Eq 45-46, default 1 */
    float damping;           /* per second, of Eq 47's P_repulsion, default 1 (N-REF-5); >= 0 */
    int keep_normal;         /* 1: integrate the raw force (Eq 47 as printed); 0: tangential part
                                only, the default (N-REF-6) */
    int fixed_projection;    /* 1: one projection direction (3.6.4 as printed); 0: a new one each
                                step, the default (N-NEIGH-2) */
    float dispersion_factor; /* Eq 48's threshold in units of c W(0, h'), default 0.5 (Figure 36) */
    float max_speed;         /* |P_repulsion| is clamped to this, default 0.25 h' / dt: the
                                repulsion limit (a particle moves at most h'/4 a step by repulsion) */
    uint32_t seed;           /* for the projection directions and the dispersion draws */
    /* Each flag 0 is the default; docs/DEVIATIONS.md names the entry. */
    int accumulate_fp32;     /* 1: pass 2 blends into RGBA32F, a measured option outside the
                                Shader Model 3.0 profile (the GeForce 6 blended FP16 targets
                                only); 0: RGBA16F, the faithful default (N-SM3-BLEND) */
    int no_speed_limit;      /* 1: |P_repulsion| unclamped, Eq 47 as printed; 0: clamped to
                                max_speed (N-NEIGH-3) */
    int front_particle_reads;/* 1: a particle reads the sums of the pixel it projects to, whoever
                                pass 1 stored there (3.6.4 as printed); 0: only its own (N-NEIGH-1) */
    int tangent_plane_dispersion; /* 1: a dispersed particle goes to j's tangent plane at h'
                                (Figure 37 as printed); 0: tilted into the surface (N-DISP-1) */
    int dispersion_exact;    /* 1: a dispersed particle goes exactly onto its comparison particle j
                                (the original method of 3.3.3 that Figure 37 improves on, for
                                Figure 37's comparison; inside the Shader Model 3.0 profile);
                                0: onto j's influence boundary, the default (Figure 37, N-DISP-1) */
    int search;              /* sp_neighbour_search; default 0, the scatter pass of 3.6.4 */
    int layers;              /* depth-peeled pass-1 layers K in [1, 4], default 1 (3.6.4's single
                                image): layer k holds the front-most particle of each pixel that
                                layers 0..k-1 did not store; pass 2 splats into one target per layer
                                (the SM 3.0 limit of 4), the gather pass reads them all (
                                DEVIATIONS N-NEIGH-PEEL) */
    unsigned zero_is_value;  /* SP_NEIGHBOURS_ZERO_* bits: those fields hold a real 0 */
    int pass1;               /* sp_pass1: 0 the point pass of 3.6.4 (default), 1 by compute
                                (GL 4.3; outside the SM 3.0 profile, N-COMPUTE-PASS1; layers = 1) */
} sp_neighbours_desc;

/* sp_neighbours_desc.pass1: how pass 1 builds the position image */
typedef enum sp_pass1 {
    SP_PASS1_POINTS = 0,     /* GL_POINTS with the depth test (glsl/positions.*): 3.6.4, inside the profile */
    SP_PASS1_COMPUTE = 1     /* compute: atomicMin of the 24-bit depth per pixel, then of the index at
                                equal depth (its first comer writes the same RGBA32F image; a
                                dispatch over the ties alone mends theirs) (glsl/pass1.comp): the
                                same map, ties to the lowest index as the point
                                pass; needs GL 4.3 (sp_context_info.compute), else sp_neighbours_create
                                fails with SP_ERR_LIMIT naming pass1 */
} sp_pass1;

typedef struct sp_neighbours_stats {
    int64_t steps;
    int64_t dispersion_events;
    int64_t draw_calls;
    double search_ms;        /* with the surface's timing flag: passes 1 and 2 */
    double integrate_ms;
    double dispersion_ms;
    int point_size;          /* pass 2 sprite diameter in pixels (scatter) */
    /* the per-pass profile (with the surface's timing flag): */
    double pass1_ms;         /* pass 1 alone */
    double pass2_ms;         /* pass 2 alone: the scatter sprites, or the gather pass (Eq 47 included) */
    int window;              /* gather: the most pixels one row or column of the window can hold */
    double pass1_stage_ms[3];/* pass1 = compute, with timing: the depth, index (the first comer writes) and tie dispatches */
} sp_neighbours_stats;

typedef struct sp_neighbours sp_neighbours;

SP_API void sp_neighbours_desc_defaults(sp_neighbours_desc *desc);
SP_API sp_result sp_neighbours_create(sp_surface *surface, const sp_neighbours_desc *desc,
                                      sp_neighbours **out);
SP_API void sp_neighbours_destroy(sp_neighbours *n);
SP_API sp_result sp_neighbours_get_desc(sp_neighbours *n, sp_neighbours_desc *out);
/* The sphere that holds every participating particle (the atoms' bounding
 * sphere grown by the surface radius and a step): the orthographic box of
 * pass 1 is the cube around it, whatever the direction. */
SP_API sp_result sp_neighbours_set_bounds(sp_neighbours *n, const float centre[3], float radius);
/* Pass 1, pass 2 and the Eq 47 integration into the surface's P_repulsion
 * (xyz) and density sigma (w; -1 where the particle was hidden). */
SP_API sp_result sp_neighbours_step(sp_neighbours *n);
/* One global dispersion event (3.3.3, Eq 48; 3.7.4, Figure 37), using the
 * densities of the last sp_neighbours_step. Its program is built on the
 * first call, so a scene without dispersion never compiles it. */
SP_API sp_result sp_neighbours_disperse(sp_neighbours *n);
/* Readbacks for measures and tests (any NULL): the pass-1 image
 * (resolution^2 * 4: position, index or -1), the pass-2 accumulation
 * (force, density) and the column-major world-to-clip matrix. */
SP_API sp_result sp_neighbours_read(sp_neighbours *n, float *image, float *accum, float *matrix16);
/* The same for layer `layer` in [0, layers) of a depth-peeled image (layer 0: sp_neighbours_read). */
SP_API sp_result sp_neighbours_read_layer(sp_neighbours *n, int layer, float *image, float *accum);
SP_API sp_result sp_neighbours_get_stats(sp_neighbours *n, sp_neighbours_stats *out);
/* Sizes that follow the surface: sets h', the position image's
 * resolution and c of Eq 45-46 of a live search, each with the bounds of
 * sp_neighbours_create; 0 keeps a value. P_repulsion is kept; the images
 * are made anew when the resolution changes; max_speed keeps its ratio to
 * h'. */
SP_API sp_result sp_neighbours_set_sizes(sp_neighbours *n, float radius, int resolution, float strength);

/* ---------------------------------------------------------------- iso-surface ray cast
 *
 * The surface F = T (Eq 43, Eq 24) ray-cast at a camera through the uploaded
 * hash (glsl/raycast.frag): the visible iso-surface the rendered particles
 * should cover (the coverage measure of surfpart.quality). Not a thesis
 * pass; the program is built by sp_raycaster_create, so a run that never
 * measures coverage never compiles it. Destroy it before its surface. */
typedef struct sp_raycast_desc {
    float centre[3];         /* a sphere holding every point with F > 0 (e.g. the */
    float radius;            /* atoms' bounding sphere grown by h), radius > 0 */
    float step;              /* march step in world units, default h / 8; lengthened
                                when the renderer's loop budget cannot march the chord */
} sp_raycast_desc;

typedef struct sp_raycast_info {
    float step;              /* the step used */
    int max_steps;           /* steps allowed per ray */
    double ms;               /* glFinish-fenced wall time of the pass */
} sp_raycast_info;

typedef struct sp_raycaster sp_raycaster;

SP_API sp_result sp_raycaster_create(sp_surface *surface, sp_raycaster **out);
SP_API void sp_raycaster_destroy(sp_raycaster *r);
/* Into `target` (RGBA32F; the camera's frustum with the aspect of the
 * target, as sp_surface_render): per pixel (1 where the ray through the
 * pixel centre meets F >= T else 0, ray parameter of the crossing (bisected)
 * or -1, F there, march steps). info may be NULL (then no glFinish). */
SP_API sp_result sp_raycaster_render(sp_raycaster *r, const sp_camera *camera, const sp_raycast_desc *desc,
                                     sp_texture *target, sp_raycast_info *info);

/* ================================================================ approximations of 3.8
 *
 * Per-cell records built beside a method-B hash (csrc/approx.c), and a
 * surface option that replaces the atoms of a particle's neighbouring cells
 * by them, the particle's own cell staying exact:
 *   AMA        the Adaptive Monopole Approximation (3.8.4, Eq 54-55): one
 *              atom per neighbour cell at the lens where the particle's
 *              sphere meets the grid cell sphere, mass Eq 55, velocity the
 *              cell's average (DEVIATIONS E-5, N-AMA-*);
 *   MULTIPOLE  the moments of Eq 74 (orders 0-2) of the kernel 1/|x - a|
 *              (Eq 59, not a smoothing kernel: 3.8.3) about an expansion
 *              centre per cell, used where Figure 40's condition
 *              |x - o| > rho holds (DEVIATIONS N-MP-*).
 * The exact path (mode 0) stays the default and compiles as before. */

/* Texels per cell record in the record texture (row-major, record r at
 * texels 6r .. 6r + 5):
 *   0 (grid cell centre xyz, cell key)        the key as in the velocity pool's w
 *   1 (average velocity xyz, atom count)
 *   2 (expansion centre o xyz, rho)           rho = max |a - o| over the cell's atoms
 *   3 (M00, M10, Re M11, Im M11)              Eq 74 with c = 1, Y_s^t normalised as
 *   4 (M20, Re M21, Im M21, Re M22)           sqrt((s-|t|)!/(s+|t|)!) P_s^|t| e^(i t phi)
 *   5 (Im M22, sphere radius, grid cells in the record, 0)
 * The cell table has one texel per bucket, laid out as the hash cell table:
 * (first record, records, 0, 0). */
#define SP_CELL_RECORD_TEXELS 6

typedef struct sp_hash_cells_desc {
    int enabled;           /* 1: sp_hash_build also builds the records (method B only) */
    int merge_buckets;     /* 1: one record per bucket, the grid cells that collide in it
                              merged (the hash structure 3.8.3 warns about); 0: one
                              record per grid cell (the leaves of Figure 42's tree) */
    float sphere_radius;   /* R of the AMA's grid cell sphere; 0: cell_size / 2, the
                              atom radius of Eq 54 when cell_size = 2 radius */
} sp_hash_cells_desc;

typedef struct sp_hash_cells_stats {
    int64_t records;             /* records built */
    int64_t colliding_buckets;   /* buckets holding more than one grid cell */
    int64_t max_records_per_bucket;
    double build_ms;             /* CPU time of the records (inside sp_hash_build) */
    int64_t bytes;               /* cell table + record texture, as uploaded */
    int table_width, table_height;
    int record_width, record_height;
    float sphere_radius;         /* resolved */
    int merge_buckets;
} sp_hash_cells_stats;

/* Sets what the next sp_hash_build builds besides the hash (desc NULL or
 * enabled 0: nothing, the default). Invalidates records already built. */
SP_API sp_result sp_hash_set_cells(sp_hash *hash, const sp_hash_cells_desc *desc);
SP_API sp_result sp_hash_get_cells_stats(sp_hash *hash, sp_hash_cells_stats *out);
/* cell_table: table_width*table_height*4 floats; records:
 * record_width*record_height*4. Either may be NULL. */
SP_API sp_result sp_hash_get_cell_textures(sp_hash *hash, float *cell_table, float *records);

typedef enum sp_approx_mode {
    SP_APPROX_EXACT = 0,         /* every atom of the 8 cells, the surface kernel (default) */
    SP_APPROX_AMA = 1,           /* 3.8.4 */
    SP_APPROX_MULTIPOLE = 2,     /* 3.8.1-3.8.3: kernel 1/|x - a|, Eq 74 for neighbour cells */
    SP_APPROX_INVERSE_EXACT = 3  /* kernel 1/|x - a| over every atom of the 8 cells: the
                                    exact function MULTIPOLE approximates */
} sp_approx_mode;

typedef struct sp_approx_desc {
    int mode;                /* sp_approx_mode; all but EXACT need hash_method B and records */
    int order;               /* MULTIPOLE: 0 monopole, 1 dipole, 2 quadrupole */
    int no_fallback;         /* MULTIPOLE: 1 uses the expansion also where |x - o| <= rho
                                (divergent, 3.8.3); 0 reads that cell's atoms instead */
    int ama_kernel;          /* AMA: 0 the surface kernel at the lens centroid (3.8.4);
                                1 the kernel averaged over the lens (N-AMA-3) */
    int fixed_atom_gradient; /* AMA kernel 0: 1 the gradient of a fixed atom at the lens
                                centroid; 0 the gradient of the approximated F (N-AMA-2) */
    int count_lookups;       /* 1: the normal texture holds (table texels, atom texels,
                                record texels, fallback cells) instead of the normal */
    float min_distance;      /* 1/|x - a| is evaluated at max(|x - a|, this); 0: 1e-3 radius */
} sp_approx_desc;

/* Switches the constraint pass to an approximation (rebuilds its program).
 * Call sp_surface_set_hash afterwards when the mode needs records. NULL:
 * back to the exact default. */
SP_API sp_result sp_surface_set_approx(sp_surface *s, const sp_approx_desc *desc);
SP_API sp_result sp_surface_get_approx(sp_surface *s, sp_approx_desc *out);

/* ---------------------------------------------------------------- probes */

/* Finding the parts of the iso-surface that no particle has reached (van
 * Kooten 2006, 4.2: a droplet that separates, a hole that opens; beyond the
 * thesis, DEVIATIONS N-PROBE-1), inside the Shader Model 3.0 profile. Each
 * constraint step first renders every particle as a point into an
 * occupancy texture (a float hash of cells of side cell_size, Eq 52-53,
 * fp16 additive blending); then in the constraint pass up to about
 * probes_per_step particles (drawn at random, each only if another particle
 * shares its occupancy cell) start a probe: a random point in a random atom's
 * sphere (the re-seeding pool) is moved onto F = T by newton_steps Newton
 * steps of Eq 43, and if it lands (|F - T| <= 1 % of T) in a 3 x 3 x 3 block
 * of occupancy cells holding no particle, the particle moves there. All of it
 * is decided on the GPU; the CPU sets uniforms. All zero: off. */
typedef struct sp_probe_desc {
    int probes_per_step;    /* expected probes per step, in [0, particle_count]; 0: off */
    float cell_size;        /* occupancy cell side, world units, > 0 when on (e.g. 2 d) */
    int hash_size;          /* occupancy buckets; 0: the smallest prime >= particle_count */
    int newton_steps;       /* Newton steps of a probe onto F = T, [1, 64]; 0: 8 */
    float accept_below;     /* a probe lands where the 3 x 3 x 3 cells hold fewer particles than
                               this, [1, 1e6]; 0: 1 (none: only where no particle is) */
    /* The adaptive count (after Witkin and Heckbert; N-ADAPT-1): the
     * particle count is a budget; a particle dies (status 1, stuck 4097: no
     * pass sees it) where its Eq 45 density sigma exceeds death_sigma; a
     * dead texel is born where its probe lands (the test above), or beside
     * its partner when the partner's sigma is below fission_sigma (fission):
     * deaths and fissions with probability adapt_rate per step, births by
     * probes with the probes' probability. */
    float adapt_rate;       /* 0: fixed count; in (0, 1]: adaptive, a particle's probability per
                               step to die where crowded, a dead texel's to split its partner */
    float death_sigma;      /* adapt: the sigma above which a particle may die, > 0 */
    float fission_sigma;    /* adapt: the sigma (>= 0: seen in pass 1) below which a particle
                               splits into its partner texel (i + k mod n, one k per step) when
                               that is dead, [0, death_sigma) */
    int alive;              /* adapt: particles alive at the next step (the rest dead),
                               [1, particle_count]; 0: all */
} sp_probe_desc;

SP_API void sp_probe_desc_defaults(sp_probe_desc *d, int particle_count);
/* Switches the probes on (rebuilds the constraint program with SP_PROBE 1)
 * or off (NULL or probes_per_step 0: the default program, no texture). */
SP_API sp_result sp_surface_set_probe(sp_surface *s, const sp_probe_desc *desc);
SP_API sp_result sp_surface_get_probe(sp_surface *s, sp_probe_desc *out);

/* ---------------------------------------------------------- vertex order */

/* The order the particles are stored in (csrc/vertex_order.c; beyond the
 * thesis, inside the Shader Model 3.0 profile: a CPU re-sort of the float
 * state textures, no shader changes). The point passes (pass 1, the pass-2
 * sprites, the render) draw the particles in index order; stored in Morton
 * (Z-order) order of their positions, consecutive points fall on nearby
 * pixels (Schuetz, Kerbl and Wimmer 2021, vertex order optimisation). Every
 * reorder_every constraint steps the state textures are read back, the
 * particles stably sorted by the 30-bit Morton code of their positions in
 * the bounds (10 bits an axis) and every per-particle texture permuted and
 * uploaded again. A re-sort changes particle indices: see docs/COMPUTE.md,
 * "Vertex order" (the seeded per-texel draws, the equal-depth tie rule, the
 * hidden-particle rule, dumps). All zero: seeded order (off). */
typedef enum sp_vertex_order {
    SP_VERTEX_ORDER_SEEDED = 0,           /* as seeded: no re-sort (the default) */
    SP_VERTEX_ORDER_MORTON = 1,           /* Morton order of the positions */
    SP_VERTEX_ORDER_MORTON_SHUFFLED = 2   /* Morton order, batches of `batch` particles shuffled */
} sp_vertex_order;

typedef struct sp_vertex_order_desc {
    int order;              /* sp_vertex_order */
    int reorder_every;      /* constraint steps between re-sorts; 0: the default (params.c) */
    int batch;              /* shuffled: particles per batch; 0: 128 (Schuetz et al. 2021) */
    float bounds_min[3];    /* the box the Morton grid spans; min < max on every axis, or */
    float bounds_max[3];    /* all six zero: the particles' own bounding box at each re-sort */
    uint32_t seed;          /* of the batch shuffle; 0: the surface's seed */
} sp_vertex_order_desc;

typedef struct sp_vertex_order_stats {
    int64_t reorders;       /* re-sorts done (those with order 0 included: none) */
    double reorder_ms;      /* their wall time: readback, sort, permutation, upload (glFinish) */
    int64_t moved;          /* particles whose index changed, summed over the re-sorts */
} sp_vertex_order_stats;

SP_API void sp_vertex_order_desc_defaults(sp_vertex_order_desc *d);
/* Sets the order (NULL: seeded, off); the next re-sort comes reorder_every
 * steps after the last one, or after this call where it changes order or
 * reorder_every (new bounds alone keep the schedule). Changes no particle
 * now (sp_surface_reorder does). */
SP_API sp_result sp_surface_set_vertex_order(sp_surface *s, const sp_vertex_order_desc *desc);
SP_API sp_result sp_surface_get_vertex_order(sp_surface *s, sp_vertex_order_desc *desc,
                                             sp_vertex_order_stats *stats);
/* Re-sorts now in the set order (seeded: nothing). permutation (may be
 * NULL): particle_count entries, the old index of the particle now at each
 * index. */
SP_API sp_result sp_surface_reorder(sp_surface *s, int32_t *permutation);
/* The same order for n points of one's own (xyz: n x 3 floats), no surface
 * needed: permutation[i] is the point to store at index i (order, batch,
 * bounds and seed from desc, reorder_every unused; shuffled: the batches as
 * a surface's first re-sort with that seed shuffles them). The mesh seeds
 * of a simulation's frame are stored in this order (docs/DEVIATIONS.md
 * N-SEED-MESH). */
SP_API sp_result sp_morton_permutation(const sp_vertex_order_desc *desc, const float *xyz, int n,
                                       int32_t *permutation);
/* The seeded index of the particle at each index (particle_count entries):
 * the composition of the re-sorts since the last sp_surface_seed (the
 * identity in seeded order). */
SP_API sp_result sp_surface_particle_ids(sp_surface *s, int32_t *ids);

/* ------------------------------------------- benchmark: pass 2 by compute */

/* A benchmark prototype, not a pipeline option (csrc/pass2_bench.c,
 * glsl/pass2_scatter.comp; outside the Shader Model 3.0 profile, GL 4.3):
 * pass 2 of 3.6.4 as a compute scatter. Each base particle adds Eq 45-46's
 * terms over its disc to per-pixel sums by atomicAdd, on floats where the
 * context has GL_NV_shader_atomic_float, else in int32 fixed point; the sums
 * land in an RGBA32F target of the position image's size, where the scatter
 * pass's blend target holds them. It reads the neighbours' last pass-1 image
 * and the surface's current positions: run it after sp_neighbours_step and
 * before the next constraint step, and it sums what that step's pass 2 summed. */
typedef struct sp_pass2_bench sp_pass2_bench;

typedef struct sp_pass2_bench_desc {
    int fixed_point;        /* 1: int32 fixed point even where float atomics exist; 0: floats if present */
    int count_contributions;/* 1: count the terms per pixel too (the overflow check; slower) */
    int max_contributors;   /* fixed point: terms one pixel may receive before an int32 sum can
                               overflow; the scale is the largest power of two with
                               max_contributors x the largest term x scale < 2^31; 0: 4096 */
} sp_pass2_bench_desc;

typedef struct sp_pass2_bench_info {
    int float_atomics_available; /* the context has GL_NV_shader_atomic_float */
    int float_atomics;      /* this run summed floats */
    double scale;           /* fixed point: units per 1 (the resolution is 1 / scale) */
    double max_term;        /* the largest |term|: c max(45 / (pi h'^4), 15 / (pi h'^3)) */
    int max_contributors;
    int most_contributions; /* with count_contributions: the most terms one pixel received; else -1 */
    double ms;              /* clear + scatter + resolve: stage_ms summed */
    double stage_ms[3];     /* each stage, glFinish-fenced */
} sp_pass2_bench_info;

SP_API sp_result sp_pass2_bench_create(sp_neighbours *n, const sp_pass2_bench_desc *desc, sp_pass2_bench **out);
SP_API sp_result sp_pass2_bench_run(sp_pass2_bench *b, sp_texture *target, sp_pass2_bench_info *info);
SP_API void sp_pass2_bench_destroy(sp_pass2_bench *b);

/* ---------------------------------------------------------------- meshes */

/* A triangle mesh drawn through sp_camera (a peer's surface, e.g.
 * splashsurf's marching cubes, beside the particles). vertices: vertex_count
 * x (x, y, z), finite; triangles: triangle_count x 3 indices below
 * vertex_count. Flat shaded and lit as the sprites are (camera.colour,
 * light_dir, background). Not part of the thesis' pipeline. */
typedef struct sp_mesh sp_mesh;
SP_API sp_result sp_mesh_create(sp_context *ctx, const float *vertices, int vertex_count,
                                const uint32_t *triangles, int triangle_count, sp_mesh **out);
SP_API void sp_mesh_destroy(sp_mesh *mesh);
SP_API sp_result sp_mesh_render(sp_mesh *mesh, const sp_camera *camera, sp_texture *target);

#ifdef __cplusplus
}
#endif
#endif /* SURFPART_H */

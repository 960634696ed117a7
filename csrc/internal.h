/* internal.h - declarations shared by the library's modules; not installed. */
#ifndef SURFPART_INTERNAL_H
#define SURFPART_INTERNAL_H

#include "surfpart.h"

#include <math.h>

#if defined(__GNUC__)
#define SP_PRINTF(a, b) __attribute__((format(printf, a, b)))
#else
#define SP_PRINTF(a, b)
#endif

/* The one error funnel (errors.c): formats the message into this thread's
 * buffer and returns `code`, so call sites read
 *     return sp__fail(SP_ERR_OUT_OF_RANGE, "hash_size = %d: must be in [1, %d]", h, max);
 * Messages name the parameter and the bound. */
sp_result sp__fail(sp_result code, const char *fmt, ...) SP_PRINTF(2, 3);

/* Monotonic clock in milliseconds. */
double sp__now_ms(void);

/* parallel.c: fn(arg, t, T) for t = 0 .. T - 1, share 0 on the calling
 * thread, the others on their own threads; returns when all are done. */
#define SP__MAX_THREADS 8
void sp__parallel(int T, void (*fn)(void *arg, int t, int T), void *arg);
/* `requested` (> 0), or the machine's online cores; at most SP__MAX_THREADS. */
int sp__cpu_threads(int requested);

/* 1 if every one of n floats is finite. */
int sp__all_finite(const float *v, size_t n);

/* Checks used at the API boundary; each returns SP_OK or a named failure. */
#define SP_CHECK_PTR(p)                                                        \
    do {                                                                       \
        if (!(p)) return sp__fail(SP_ERR_INVALID_ARGUMENT, "%s: must not be NULL", #p); \
    } while (0)

#define SP_TRY(expr)                                                           \
    do {                                                                       \
        sp_result sp__r = (expr);                                              \
        if (sp__r != SP_OK) return sp__r;                                      \
    } while (0)

/* Floats represent every integer below 2^24 exactly: the bound for counts
 * and indices that the shaders address in float arithmetic (3.6.2). */
#define SP_FLOAT_EXACT_INT 16777216
/* gallivm's LP_MAX_TGSI_LOOP_ITERATIONS (Mesa src/gallium/auxiliary/gallivm). */
#define SP_GALLIVM_LOOP_LIMIT 65535

/* The resolved descriptor a hash was created with (hash.c). */
sp_result sp__hash_desc(sp_hash *hash, sp_hash_desc *out);
/* The built hash's table and pools, as sp_hash_get_textures copies them (no copy). */
sp_result sp__hash_arrays(sp_hash *hash, const float **table, const float **position_pool,
                          const float **velocity_pool);

/* Checks every field of descriptor `s` (of struct `desc`, e.g.
 * "sp_surface_desc") against the parameter table (params.c): NaN or inf
 * SP_ERR_INVALID_ARGUMENT, out of bounds SP_ERR_OUT_OF_RANGE, the message
 * naming the field, the value and the bound. */
sp_result sp__params_check(const char *desc, const void *s);
/* One value against the row `name` of struct `desc`, for arguments that are
 * not in a descriptor (sp_hash_indices' hash size and cell size). */
sp_result sp__param_check_value(const char *desc, const char *name, double v);

/* The normalisation K of the smoothing kernels of 2.3, in one place:
 * W_poly6(r, h) = K (h^2 - r^2)^3, K = 315 / (64 pi h^9) (Eq 19), and
 * W_spiky(r, h) = K (h - r)^3, K = 15 / (pi h^6) (Example 1, Eq 20). */
static inline double sp__kernel_norm(int kernel, double h)
{
    return kernel == SP_KERNEL_SPIKY ? 15.0 / (M_PI * pow(h, 6)) : 315.0 / (64.0 * M_PI * pow(h, 9));
}

/* W(0, h): K h^6 (poly6) or K h^3 (spiky), a lone atom's peak; the
 * default c of Eq 43 is its inverse (DEVIATIONS N-REF-1). */
static inline double sp__kernel_w0(int kernel, double h)
{
    return sp__kernel_norm(kernel, h) * (kernel == SP_KERNEL_SPIKY ? pow(h, 3) : pow(h, 6));
}

/* xorshift32 (Marsaglia 2003): tiny, seeded, the same on every machine;
 * the library's one CPU random generator (seeding, projection directions). */
static inline uint32_t sp__xorshift32(uint32_t *state)
{
    uint32_t x = *state;
    x ^= x << 13;
    x ^= x >> 17;
    x ^= x << 5;
    return *state = x;
}

/* The camera of sp_surface_render (render.c), shared with the mesh renderer
 * (mesh.c): column-major look-at and perspective matrices, the checks of a
 * camera whose defaults are filled, and a 3-vector normalised in place. */
void sp__camera_basis(const sp_camera *c, double f[3], double s[3], double u[3]);
void sp__view_matrix(const sp_camera *c, float m[16]);
void sp__projection_matrix(const sp_camera *c, double aspect, float m[16]);
void sp__camera_uniforms(sp_program *p, const sp_camera *c, double aspect);
sp_result sp__check_camera(const sp_camera *c);
void sp__normalize(double v[3]);

#endif

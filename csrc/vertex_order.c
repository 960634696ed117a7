/* vertex_order.c - the particles' storage order (sp_vertex_order_desc):
 * seeded (as sp_surface_seed leaves them, the default), Morton order of
 * their positions, or Morton order with batches shuffled (Schuetz, Kerbl
 * and Wimmer, Rendering Point Clouds with Compute Shaders and Vertex Order
 * Optimization, CGF 40(4), 2021). Beyond the thesis; inside the Shader
 * Model 3.0 profile: the re-sort reads the float state textures back, sorts
 * on the CPU and uploads them again (glReadPixels, glTexSubImage2D); no
 * shader changes (docs/SM3_PROFILE.md, docs/COMPUTE.md "Vertex order").
 *
 * A re-sort: read back every per-particle state texture (position and
 * status, velocity and F, normal and |F^x|, P_repulsion and sigma), the
 * 30-bit Morton code of each position on a 1024^3 grid over the bounds
 * (double arithmetic: q = floor((p - lo) (1024 / (hi - lo))) clamped to
 * [0, 1023]; bit 3b + k of the code is bit b of axis k's q), a stable LSD
 * radix sort of the codes (equal codes keep their index order), then the
 * same permutation applied to every texture. The other half of the
 * position ping-pong and the neighbours' P_repulsion ping-pong are scratch,
 * rewritten by the next pass, and are left alone. Deterministic: the sort
 * is stable and the shuffle is drawn from (seed, re-sort number). */
#include "surface_internal.h"

#include <stdlib.h>
#include <string.h>

#define SP_MORTON_BITS 10
#define SP_VO_TEXTURES 4

struct sp__vertex_order {
    sp_vertex_order_desc desc;
    sp_vertex_order_stats stats;
    int steps;             /* constraint steps since the last re-sort or set */
    int32_t *ids;          /* the seeded index at each index; NULL: the identity */
    uint32_t *codes, *tmp_codes;
    int32_t *perm, *tmp_perm;
    float *state;          /* SP_VO_TEXTURES x the texture's floats */
    size_t state_floats;
};

void sp_vertex_order_desc_defaults(sp_vertex_order_desc *d)
{
    if (!d) return;
    if (d->reorder_every == 0) d->reorder_every = 16;
    if (d->batch == 0) d->batch = 128;
}

static uint32_t sp__spread10(uint32_t v)
{
    uint32_t x = v & 0x3ffu;
    x = (x | (x << 16)) & 0x030000ffu;
    x = (x | (x << 8)) & 0x0300f00fu;
    x = (x | (x << 4)) & 0x030c30c3u;
    x = (x | (x << 2)) & 0x09249249u;
    return x;
}

static int sp__bounds_set(const sp_vertex_order_desc *d)
{
    for (int k = 0; k < 3; ++k)
        if (d->bounds_min[k] != 0.0f || d->bounds_max[k] != 0.0f) return 1;
    return 0;
}

static sp_result sp__validate(const sp_vertex_order_desc *d)
{
    if (d->order < SP_VERTEX_ORDER_SEEDED || d->order > SP_VERTEX_ORDER_MORTON_SHUFFLED)
        return sp__fail(SP_ERR_INVALID_ARGUMENT,
                        "vertex_order.order = %d: must be 0 (seeded), 1 (morton) or 2 (morton_shuffled)", d->order);
    SP_TRY(sp__params_check("sp_vertex_order_desc", d));
    if (sp__bounds_set(d))
        for (int k = 0; k < 3; ++k)
            if (!(d->bounds_min[k] < d->bounds_max[k]))
                return sp__fail(SP_ERR_OUT_OF_RANGE,
                                "vertex_order.bounds_min[%d] = %g: must be < bounds_max[%d] = %g (or all six zero: "
                                "the particles' own box)",
                                k, (double)d->bounds_min[k], k, (double)d->bounds_max[k]);
    return SP_OK;
}

static void sp__vo_free(struct sp__vertex_order *v)
{
    if (!v) return;
    free(v->ids);
    free(v->codes);
    free(v->tmp_codes);
    free(v->perm);
    free(v->tmp_perm);
    free(v->state);
    free(v);
}

void sp__vertex_order_destroy(sp_surface *s)
{
    sp__vo_free(s->vorder);
    s->vorder = NULL;
}

static sp_result sp__vo_get(sp_surface *s, struct sp__vertex_order **out)
{
    if (!s->vorder) {
        s->vorder = calloc(1, sizeof *s->vorder);
        if (!s->vorder) return sp__fail(SP_ERR_OUT_OF_MEMORY, "vertex order: out of memory");
        sp_vertex_order_desc_defaults(&s->vorder->desc);
    }
    *out = s->vorder;
    return SP_OK;
}

sp_result sp_surface_set_vertex_order(sp_surface *s, const sp_vertex_order_desc *desc)
{
    SP_CHECK_PTR(s);
    sp_vertex_order_desc d = {0};
    if (desc) d = *desc;
    sp_vertex_order_desc_defaults(&d);
    SP_TRY(sp__validate(&d));
    struct sp__vertex_order *v = NULL;
    SP_TRY(sp__vo_get(s, &v));
    /* new bounds alone (atoms that move) keep the schedule */
    if (d.order != v->desc.order || d.reorder_every != v->desc.reorder_every) v->steps = 0;
    v->desc = d;
    return SP_OK;
}

sp_result sp_surface_get_vertex_order(sp_surface *s, sp_vertex_order_desc *desc, sp_vertex_order_stats *stats)
{
    SP_CHECK_PTR(s);
    sp_vertex_order_desc d = {0};
    sp_vertex_order_stats st = {0};
    sp_vertex_order_desc_defaults(&d);
    if (s->vorder) {
        d = s->vorder->desc;
        st = s->vorder->stats;
    }
    if (desc) *desc = d;
    if (stats) *stats = st;
    return SP_OK;
}

sp_result sp_surface_particle_ids(sp_surface *s, int32_t *ids)
{
    SP_CHECK_PTR(s);
    SP_CHECK_PTR(ids);
    int n = s->desc.particle_count;
    if (s->vorder && s->vorder->ids) memcpy(ids, s->vorder->ids, (size_t)n * sizeof *ids);
    else
        for (int i = 0; i < n; ++i) ids[i] = i;
    return SP_OK;
}

void sp__vertex_order_seeded(sp_surface *s)
{
    if (!s->vorder) return;
    free(s->vorder->ids);
    s->vorder->ids = NULL;
    s->vorder->steps = 0;
}

static sp_result sp__vo_buffers(struct sp__vertex_order *v, int n, size_t floats)
{
    if (!v->codes) {
        v->codes = malloc((size_t)n * sizeof *v->codes);
        v->tmp_codes = malloc((size_t)n * sizeof *v->tmp_codes);
        v->perm = malloc((size_t)n * sizeof *v->perm);
        v->tmp_perm = malloc((size_t)n * sizeof *v->tmp_perm);
    }
    if (!v->ids) {
        v->ids = malloc((size_t)n * sizeof *v->ids);
        if (v->ids)
            for (int i = 0; i < n; ++i) v->ids[i] = i;
    }
    if (v->state_floats < floats) {
        free(v->state);
        v->state = malloc(floats * SP_VO_TEXTURES * sizeof *v->state);
        v->state_floats = v->state ? floats : 0;
    }
    if (!v->codes || !v->tmp_codes || !v->perm || !v->tmp_perm || !v->ids || !v->state)
        return sp__fail(SP_ERR_OUT_OF_MEMORY, "vertex order: buffers for %d particles", n);
    return SP_OK;
}

/* The Morton codes of the n positions (`stride` floats apart: 4 in a state
 * texture) in the box: the desc's, or the particles' own (a flat axis maps
 * to 0). */
static void sp__morton(const sp_vertex_order_desc *d, const float *pos, int n, int stride, uint32_t *codes)
{
    double lo[3], hi[3];
    if (sp__bounds_set(d)) {
        for (int k = 0; k < 3; ++k) {
            lo[k] = d->bounds_min[k];
            hi[k] = d->bounds_max[k];
        }
    } else {
        for (int k = 0; k < 3; ++k) {
            lo[k] = HUGE_VAL;
            hi[k] = -HUGE_VAL;
        }
        for (int i = 0; i < n; ++i)
            for (int k = 0; k < 3; ++k) {
                double x = pos[(size_t)stride * i + k];
                if (x < lo[k]) lo[k] = x;
                if (x > hi[k]) hi[k] = x;
            }
    }
    const double cells = (double)(1u << SP_MORTON_BITS);
    double scale[3];
    for (int k = 0; k < 3; ++k) scale[k] = hi[k] > lo[k] ? cells / (hi[k] - lo[k]) : 0.0;
    for (int i = 0; i < n; ++i) {
        uint32_t code = 0;
        for (int k = 0; k < 3; ++k) {
            double q = floor((pos[(size_t)stride * i + k] - lo[k]) * scale[k]);
            if (!(q >= 0.0)) q = 0.0;   /* NaN too */
            if (q > cells - 1.0) q = cells - 1.0;
            code |= sp__spread10((uint32_t)q) << k;
        }
        codes[i] = code;
    }
}

/* Stable LSD radix sort of the codes, three 10-bit digits; perm: the old
 * index at each sorted place. */
static void sp__radix(struct sp__vertex_order *v, int n)
{
    uint32_t *c = v->codes, *c2 = v->tmp_codes;
    int32_t *p = v->perm, *p2 = v->tmp_perm;
    for (int i = 0; i < n; ++i) p[i] = i;
    for (int pass = 0; pass < 3; ++pass) {
        int shift = 10 * pass;
        size_t count[1025] = {0};
        for (int i = 0; i < n; ++i) count[((c[i] >> shift) & 1023u) + 1]++;
        for (int b = 0; b < 1024; ++b) count[b + 1] += count[b];
        for (int i = 0; i < n; ++i) {
            size_t at = count[(c[i] >> shift) & 1023u]++;
            c2[at] = c[i];
            p2[at] = p[i];
        }
        uint32_t *tc = c; c = c2; c2 = tc;
        int32_t *tp = p; p = p2; p2 = tp;
    }
    /* three passes: the result sits in the tmp buffers; swap them in */
    v->codes = c;
    v->tmp_codes = c2;
    v->perm = p;
    v->tmp_perm = p2;
}

/* Batches of `batch` consecutive sorted particles, the batches' order
 * shuffled (Fisher-Yates, xorshift32 of seed and re-sort number). */
static void sp__shuffle_batches(struct sp__vertex_order *v, int n, uint32_t seed, int64_t round)
{
    int b = v->desc.batch;
    int nb = (n + b - 1) / b;
    int32_t *order = v->tmp_codes ? (int32_t *)v->tmp_codes : NULL; /* nb <= n entries of scratch */
    for (int i = 0; i < nb; ++i) order[i] = i;
    uint32_t st = seed ^ (0x9E3779B9u * (uint32_t)(round + 1));
    if (!st) st = 0x9E3779B9u;
    for (int k = 0; k < 8; ++k) sp__xorshift32(&st);
    for (int i = nb - 1; i > 0; --i) {
        int j = (int)(((uint64_t)sp__xorshift32(&st) * (uint64_t)(i + 1)) >> 32);
        int32_t t = order[i];
        order[i] = order[j];
        order[j] = t;
    }
    int at = 0;
    for (int i = 0; i < nb; ++i) {
        int first = order[i] * b, last = first + b < n ? first + b : n;
        for (int k = first; k < last; ++k) v->tmp_perm[at++] = v->perm[k];
    }
    int32_t *t = v->perm;
    v->perm = v->tmp_perm;
    v->tmp_perm = t;
}

sp_result sp_surface_reorder(sp_surface *s, int32_t *permutation)
{
    SP_CHECK_PTR(s);
    int n = s->desc.particle_count;
    struct sp__vertex_order *v = s->vorder;
    if (!v || v->desc.order == SP_VERTEX_ORDER_SEEDED) {
        if (permutation)
            for (int i = 0; i < n; ++i) permutation[i] = i;
        return SP_OK;
    }
    SP_TRY(sp__bind(s->ctx));
    /* the passes still queued (the constraint step just issued) are theirs, not the re-sort's */
    if (s->desc.timing) s->ctx->gl.Finish();
    double t0 = sp__now_ms();
    size_t floats = (size_t)s->width * s->height * 4u;
    SP_TRY(sp__vo_buffers(v, n, floats));
    sp_texture *tex[SP_VO_TEXTURES] = {s->position[s->cur], s->velocity, s->normal, s->repulsion};
    for (int t = 0; t < SP_VO_TEXTURES; ++t) SP_TRY(sp_texture_read(tex[t], v->state + t * floats, floats));
    s->stats.bytes_read_back += (int64_t)(SP_VO_TEXTURES * floats * sizeof(float));
    sp__morton(&v->desc, v->state, n, 4, v->codes);
    sp__radix(v, n);
    if (v->desc.order == SP_VERTEX_ORDER_MORTON_SHUFFLED) sp__shuffle_batches(v, n, v->desc.seed ? v->desc.seed : s->desc.seed, v->stats.reorders);
    SP_TRY(sp__surface_staging(s, floats));
    int64_t moved = 0;
    for (int i = 0; i < n; ++i) moved += v->perm[i] != i;
    for (int t = 0; t < SP_VO_TEXTURES; ++t) {
        const float *src = v->state + t * floats;
        float *dst = s->staging;
        memcpy(dst, src, floats * sizeof *dst);    /* the unused texels past n as they were */
        for (int i = 0; i < n; ++i) memcpy(dst + 4 * (size_t)i, src + 4 * (size_t)v->perm[i], 4 * sizeof *dst);
        SP_TRY(sp_texture_upload(tex[t], dst, floats));
    }
    s->stats.bytes_uploaded += (int64_t)(SP_VO_TEXTURES * floats * sizeof(float));
    for (int i = 0; i < n; ++i) v->tmp_perm[i] = v->ids[v->perm[i]];
    memcpy(v->ids, v->tmp_perm, (size_t)n * sizeof *v->ids);
    if (permutation) memcpy(permutation, v->perm, (size_t)n * sizeof *permutation);
    if (s->desc.timing) s->ctx->gl.Finish();
    v->stats.reorders++;
    v->stats.moved += moved;
    v->stats.reorder_ms += sp__now_ms() - t0;
    v->steps = 0;
    return SP_OK;
}

/* After one constraint step (sp_surface_step): a re-sort when due. The
 * adaptive count's pending alive (csrc/adapt.c: the first `alive` indices
 * live) is applied by the step before any re-sort can run. Returns the
 * milliseconds it took (0: none). */
sp_result sp__vertex_order_after_step(sp_surface *s, double *ms)
{
    *ms = 0.0;
    struct sp__vertex_order *v = s->vorder;
    if (!v || v->desc.order == SP_VERTEX_ORDER_SEEDED) return SP_OK;
    if (++v->steps < v->desc.reorder_every || s->probe.alive_pending) return SP_OK;
    double before = v->stats.reorder_ms;
    sp_result r = sp_surface_reorder(s, NULL);
    if (r != SP_OK) return sp__fail(r, "vertex order re-sort: %s", sp_last_error());
    *ms = v->stats.reorder_ms - before;
    return SP_OK;
}

sp_result sp_morton_permutation(const sp_vertex_order_desc *desc, const float *xyz, int n, int32_t *permutation)
{
    SP_CHECK_PTR(desc);
    if (n < 0) return sp__fail(SP_ERR_OUT_OF_RANGE, "morton_permutation: n = %d: must be >= 0", n);
    if (n > 0) {
        SP_CHECK_PTR(xyz);
        SP_CHECK_PTR(permutation);
    }
    sp_vertex_order_desc d = *desc;
    sp_vertex_order_desc_defaults(&d);
    SP_TRY(sp__validate(&d));
    if (n == 0) return SP_OK;
    if (d.order == SP_VERTEX_ORDER_SEEDED) {
        for (int i = 0; i < n; ++i) permutation[i] = i;
        return SP_OK;
    }
    struct sp__vertex_order v = {.desc = d};
    v.codes = malloc((size_t)n * sizeof *v.codes);
    v.tmp_codes = malloc((size_t)n * sizeof *v.tmp_codes);
    v.perm = malloc((size_t)n * sizeof *v.perm);
    v.tmp_perm = malloc((size_t)n * sizeof *v.tmp_perm);
    sp_result r = SP_OK;
    if (!v.codes || !v.tmp_codes || !v.perm || !v.tmp_perm) {
        r = sp__fail(SP_ERR_OUT_OF_MEMORY, "morton_permutation: buffers for %d points", n);
    } else {
        sp__morton(&d, xyz, n, 3, v.codes);
        sp__radix(&v, n);
        if (d.order == SP_VERTEX_ORDER_MORTON_SHUFFLED) sp__shuffle_batches(&v, n, d.seed, 0);
        memcpy(permutation, v.perm, (size_t)n * sizeof *permutation);
    }
    free(v.codes);
    free(v.tmp_codes);
    free(v.perm);
    free(v.tmp_perm);
    return r;
}

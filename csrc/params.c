/* params.c - every number a descriptor holds, with its bounds, in one table.
 *
 * The library checks each descriptor against this table (sp__params_check,
 * called by sp_atoms_create, sp_hash_create, sp_surface_create,
 * sp_neighbours_create and sp_surface_render), and the Python scene schema
 * reads its defaults and bounds from it (sp_param_*), so the two cannot
 * disagree. Defaults are not written here: they are what the descriptor's
 * sp_*_defaults function fills into an all-zero struct, read back through
 * the field's offset. Checks that involve more than one field (Euler
 * stability phi dt < 2, dt <= sp_atoms_max_dt, the cell size of method B,
 * the limits of the GL context) stay beside the code they protect and are
 * named in the field's doc line. Choices (enums and 0/1 flags) are not
 * numbers: their names are in surfpart.h, and each module checks them. */
#include "internal.h"

#include <float.h>
#include <pthread.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#define INF HUGE_VAL

typedef struct sp__param {
    sp_param_info info;  /* default_value is filled on first use */
    size_t offset;
    const char *prefix;  /* how messages name the struct: "desc.", "camera.", "" */
} sp__param;

/* P(struct, prefix, field, type, min, max, min_open, max_open, derived, zero_bit, doc) */
#define P(S, PRE, F, T, LO, HI, LOO, HIO, DER, ZB, DOC) \
    {{#S, #F, T, LO, HI, LOO, HIO, {0, 0, 0}, DER, ZB, DOC}, offsetof(S, F), PRE}

static sp__param sp__table[] = {
    /* sp_atoms_desc: the SPH simulation of section 2 (csrc/atoms.c) */
    P(sp_atoms_desc, "desc.", count, SP_PARAM_INT, 1, SP_FLOAT_EXACT_INT - 1, 0, 0, 0, 0,
      "atoms; float-exact indices (3.6.2)"),
    P(sp_atoms_desc, "desc.", kernel_radius, SP_PARAM_FLOAT, 0, INF, 1, 1, 0, 0, "h of the SPH kernels (3.7.1: 7)"),
    P(sp_atoms_desc, "desc.", rest_density, SP_PARAM_FLOAT, 0, INF, 1, 1, 0, 0, "rho0 of Eq 4 (3.7.1: 0.05)"),
    P(sp_atoms_desc, "desc.", mass, SP_PARAM_FLOAT, 0, INF, 1, 1, 0, 0,
      "per atom (DEVIATIONS N-ATOMS-1: 1.75 reproduces Tables 1-4)"),
    P(sp_atoms_desc, "desc.", stiffness, SP_PARAM_FLOAT, 0, INF, 1, 1, 0, 0, "k of Eq 4"),
    P(sp_atoms_desc, "desc.", viscosity, SP_PARAM_FLOAT, 0, INF, 1, 1, 0, 0, "mu of Eq 6"),
    P(sp_atoms_desc, "desc.", dt, SP_PARAM_FLOAT, 0, INF, 1, 1, 0, 0,
      "SPH time step; also <= sp_atoms_max_dt = min(0.4 h / sqrt(k), 0.125 h^2 rho0 / mu)"),
    P(sp_atoms_desc, "desc.", gravity, SP_PARAM_FLOAT3, -INF, INF, 1, 1, 0, 0,
      "with SP_ATOMS_GRAVITY; an all-zero vector selects the default"),
    P(sp_atoms_desc, "desc.", box_min, SP_PARAM_FLOAT3, -INF, INF, 1, 1, 0, 0,
      "walls; each component < box_max's with SP_ATOMS_WALLS"),
    P(sp_atoms_desc, "desc.", box_max, SP_PARAM_FLOAT3, -INF, INF, 1, 1, 0, 0, "walls"),
    P(sp_atoms_desc, "desc.", wall_stiffness, SP_PARAM_FLOAT, 0, INF, 1, 1, 0, 0, "penalty of the walls"),
    P(sp_atoms_desc, "desc.", bullet_position, SP_PARAM_FLOAT3, -INF, INF, 1, 1, 0, 0, "bullet centre at t = 0"),
    P(sp_atoms_desc, "desc.", bullet_velocity, SP_PARAM_FLOAT3, -INF, INF, 1, 1, 0, 0, "bullet velocity"),
    P(sp_atoms_desc, "desc.", bullet_radius, SP_PARAM_FLOAT, 0, INF, 1, 1, 0, 0, "bullet sphere radius"),
    P(sp_atoms_desc, "desc.", max_speed, SP_PARAM_FLOAT, 0, INF, 1, 1, 0, 0, "atom speeds are clamped to this"),
    P(sp_atoms_desc, "desc.", threads, SP_PARAM_INT, 0, 64, 0, 0, 0, 0,
      "CPU threads of Eq 14-17's sums; 0: the machine's online cores (at most 8 run)"),

    /* sp_hash_desc: the spatial hash of 3.6.2-3.6.3 (csrc/hash.c) */
    P(sp_hash_desc, "", hash_size, SP_PARAM_INT, 1, SP_FLOAT_EXACT_INT - 1, 0, 0, 0, 0,
      "buckets h of Eq 53 (Table 1)"),
    P(sp_hash_desc, "", cell_size, SP_PARAM_FLOAT, 0, INF, 1, 1, 1, 0,
      "s of Eq 52; default 1.5, 2 radius for method B, which needs >= 2 radius"),
    P(sp_hash_desc, "", offset, SP_PARAM_FLOAT, -INF, INF, 1, 1, 0, 0, "c of Eq 52"),
    P(sp_hash_desc, "", radius, SP_PARAM_FLOAT, 0, INF, 1, 1, 0, 0, "influence radius of the visualisation (h of Eq 43)"),
    P(sp_hash_desc, "", texture_width, SP_PARAM_INT, 1, INT32_MAX, 0, 0, 1, 0,
      "width of the table and pool textures; <= max_texture_size"),
    P(sp_hash_desc, "", max_texture_size, SP_PARAM_INT, 1, INT32_MAX, 0, 0, 0, 0, "the limit the pool must fit"),
    P(sp_hash_desc, "", threads, SP_PARAM_INT, 0, 64, 0, 0, 0, 0,
      "CPU threads of sp_hash_build; 0: the machine's online cores (at most 8 run)"),

    /* sp_surface_desc: surface particles, Eq 36-43 (csrc/surface.c) */
    P(sp_surface_desc, "", particle_count, SP_PARAM_INT, 1, SP_FLOAT_EXACT_INT - 1, 0, 0, 0, 0,
      "particles (3.7.2: 65536); also <= GL_MAX_TEXTURE_SIZE^2"),
    P(sp_surface_desc, "", radius, SP_PARAM_FLOAT, 1e-3, 1e4, 0, 0, 0, 0,
      "h of Eq 43 (3.7.1, Figure 22: 3); keeps W_poly6 and |F^x|^2 finite in float"),
    P(sp_surface_desc, "", scale, SP_PARAM_FLOAT, 0, INF, 1, 1, 1, 0,
      "c of Eq 43; default 1 / W(0, h); c W(0, h) must lie in [1e-6, 1e6]"),
    P(sp_surface_desc, "", threshold, SP_PARAM_FLOAT, 0, 1e30, 1, 0, 0, 0, "T of Eq 24 (DEVIATIONS N-REF-1)"),
    P(sp_surface_desc, "", feedback, SP_PARAM_FLOAT, 0, INF, 0, 1, 0, SP_SURFACE_ZERO_FEEDBACK,
      "phi of Eq 33 per second; feedback * dt < 2 (Euler stability)"),
    P(sp_surface_desc, "", dt, SP_PARAM_FLOAT, 0, 10, 1, 0, 0, 0, "surface time step"),
    P(sp_surface_desc, "", max_step, SP_PARAM_FLOAT, 0, 1e6, 1, 0, 0, 0,
      "bound on the Eq 36 correction per step (DEVIATIONS N-REF-4)"),
    P(sp_surface_desc, "", eps_grad, SP_PARAM_FLOAT, 1e-12, 1, 0, 0, 0, 0,
      "|F^x| below eps_grad c W(0, h) / h is degenerate (DEVIATIONS N-REF-3)"),
    P(sp_surface_desc, "", seed, SP_PARAM_UINT, 0, 4294967295.0, 0, 0, 0, 0, "of the GPU re-seeding draws"),
    P(sp_surface_desc, "", trap_steps, SP_PARAM_INT, 1, 4096, 0, 0, 0, 0,
      "steps off the surface before a particle is re-seeded (N-SURF-TRAP)"),
    P(sp_surface_desc, "", trap_residual, SP_PARAM_FLOAT, 0, 1e6, 1, 0, 0, 0, "|F - T| / T that counts as off the surface"),

    /* sp_neighbours_desc: the image-space search of 3.6.4, Eq 45-48 (csrc/neighbours.c) */
    P(sp_neighbours_desc, "", resolution, SP_PARAM_INT, 16, 16384, 0, 0, 0, 0,
      "side of the position image in pixels; also <= GL_MAX_TEXTURE_SIZE"),
    P(sp_neighbours_desc, "", radius, SP_PARAM_FLOAT, 1e-3, 1e4, 0, 0, 0, 0,
      "h' of Eq 45-46; keeps W_spiky(0, h') finite in float"),
    P(sp_neighbours_desc, "", strength, SP_PARAM_FLOAT, 0, 1e6, 1, 0, 0, 0, "c of Eq 45-46"),
    P(sp_neighbours_desc, "", damping, SP_PARAM_FLOAT, 0, INF, 0, 1, 0, SP_NEIGHBOURS_ZERO_DAMPING,
      "per second, of Eq 47's P_repulsion (DEVIATIONS N-REF-5); 0 is Eq 47 exactly"),
    P(sp_neighbours_desc, "", dispersion_factor, SP_PARAM_FLOAT, 0, INF, 1, 1, 0, 0,
      "Eq 48's threshold in units of c W(0, h') (3.7.4, Figure 36: 0.5)"),
    P(sp_neighbours_desc, "", max_speed, SP_PARAM_FLOAT, 0, INF, 0, 1, 1, 0,
      "|P_repulsion| is clamped to this; 0: 0.25 h' / dt (N-NEIGH-3)"),
    P(sp_neighbours_desc, "", layers, SP_PARAM_INT, 1, 4, 0, 0, 0, 0,
      "depth-peeled pass-1 layers (N-NEIGH-PEEL); 4: the Shader Model 3.0 render targets of pass 2"),
    P(sp_neighbours_desc, "", seed, SP_PARAM_UINT, 0, 4294967295.0, 0, 0, 0, 0, "projection directions, dispersion draws"),

    /* sp_vertex_order_desc: the particles' storage order (csrc/vertex_order.c) */
    P(sp_vertex_order_desc, "vertex_order.", reorder_every, SP_PARAM_INT, 1, 1000000, 0, 0, 0, 0,
      "constraint steps between re-sorts of the state into Morton order"),
    P(sp_vertex_order_desc, "vertex_order.", batch, SP_PARAM_INT, 1, 1048576, 0, 0, 0, 0,
      "morton_shuffled: particles per shuffled batch (Schuetz et al. 2021: 128)"),
    P(sp_vertex_order_desc, "vertex_order.", bounds_min, SP_PARAM_FLOAT3, -INF, INF, 1, 1, 0, 0,
      "the Morton grid's box; < bounds_max per axis, all six zero: the particles' own box"),
    P(sp_vertex_order_desc, "vertex_order.", bounds_max, SP_PARAM_FLOAT3, -INF, INF, 1, 1, 0, 0,
      "the Morton grid's box"),
    P(sp_vertex_order_desc, "vertex_order.", seed, SP_PARAM_UINT, 0, 4294967295.0, 0, 0, 0, 0,
      "of the batch shuffle; 0: the surface's seed"),

    /* sp_camera: the point-sprite render (csrc/render.c) */
    P(sp_camera, "camera.", eye, SP_PARAM_FLOAT3, -INF, INF, 1, 1, 0, 0, "must differ from target"),
    P(sp_camera, "camera.", target, SP_PARAM_FLOAT3, -INF, INF, 1, 1, 0, 0, "the point looked at"),
    P(sp_camera, "camera.", up, SP_PARAM_FLOAT3, -INF, INF, 1, 1, 0, 0, "an all-zero vector selects the default"),
    P(sp_camera, "camera.", fov_y_degrees, SP_PARAM_FLOAT, 0, 180, 1, 1, 0, 0, "vertical field of view"),
    P(sp_camera, "camera.", near_plane, SP_PARAM_FLOAT, 0, INF, 1, 1, 0, 0, "< far_plane"),
    P(sp_camera, "camera.", far_plane, SP_PARAM_FLOAT, 0, INF, 1, 1, 0, 0, "> near_plane"),
    P(sp_camera, "camera.", sprite_radius, SP_PARAM_FLOAT, 0, INF, 1, 1, 0, 0,
      "world units; the drawn disc (3.7.3, Figures 33-35)"),
    P(sp_camera, "camera.", background, SP_PARAM_FLOAT3, 0, 1, 0, 0, 0, SP_CAMERA_ZERO_BACKGROUND, "RGB"),
    P(sp_camera, "camera.", colour, SP_PARAM_FLOAT3, 0, 1, 0, 0, 0, SP_CAMERA_ZERO_COLOUR, "RGB of the discs"),
    P(sp_camera, "camera.", light_dir, SP_PARAM_FLOAT3, -INF, INF, 1, 1, 0, 0, "towards the light"),
    P(sp_camera, "camera.", density_ref, SP_PARAM_FLOAT, 0, INF, 1, 1, 0, 0, "mode 2: the density drawn red"),
};
#undef P

#define SP__PARAM_COUNT ((int)(sizeof sp__table / sizeof *sp__table))

static void sp__read_defaults(sp__param *p, const void *filled)
{
    const char *at = (const char *)filled + p->offset;
    switch (p->info.type) {
    case SP_PARAM_INT: p->info.default_value[0] = *(const int *)at; break;
    case SP_PARAM_UINT: p->info.default_value[0] = *(const uint32_t *)at; break;
    case SP_PARAM_FLOAT: p->info.default_value[0] = *(const float *)at; break;
    default:
        for (int k = 0; k < 3; ++k) p->info.default_value[k] = ((const float *)at)[k];
    }
}

static pthread_once_t sp__once = PTHREAD_ONCE_INIT;

static void sp__fill_defaults(void)
{
    sp_atoms_desc a = {0};
    sp_hash_desc h = {0};
    sp_surface_desc s = {0};
    sp_neighbours_desc n = {0};
    sp_camera c = {0};
    sp_vertex_order_desc v = {0};
    sp_vertex_order_desc_defaults(&v);
    sp_atoms_desc_defaults(&a);
    sp_hash_desc_defaults(&h);
    sp_surface_desc_defaults(&s);
    sp_neighbours_desc_defaults(&n);
    sp_camera_defaults(&c);
    for (int i = 0; i < SP__PARAM_COUNT; ++i) {
        sp__param *p = &sp__table[i];
        const char *d = p->info.desc;
        const void *src = !strcmp(d, "sp_atoms_desc")        ? (const void *)&a
                          : !strcmp(d, "sp_hash_desc")       ? (const void *)&h
                          : !strcmp(d, "sp_surface_desc")    ? (const void *)&s
                          : !strcmp(d, "sp_neighbours_desc") ? (const void *)&n
                          : !strcmp(d, "sp_vertex_order_desc") ? (const void *)&v
                                                             : (const void *)&c;
        sp__read_defaults(p, src);
    }
}

int sp_param_count(void) { return SP__PARAM_COUNT; }

const sp_param_info *sp_param_at(int index)
{
    if (index < 0 || index >= SP__PARAM_COUNT) return NULL;
    pthread_once(&sp__once, sp__fill_defaults);
    return &sp__table[index].info;
}

static const sp__param *sp__row(const char *desc, const char *name);

const sp_param_info *sp_param_find(const char *desc, const char *name)
{
    if (!desc || !name) return NULL;
    const sp__param *p = sp__row(desc, name);
    if (!p) return NULL;
    pthread_once(&sp__once, sp__fill_defaults);
    return &p->info;
}

/* "[1, 16777215]", "(0, 10]", "> 0", ">= 0" */
static void sp__bound_text(const sp_param_info *p, char *out, size_t size)
{
    int lo = isfinite(p->min), hi = isfinite(p->max);
    if (lo && hi)
        snprintf(out, size, "must be in %c%.10g, %.10g%c", p->min_open ? '(' : '[', p->min, p->max,
                 p->max_open ? ')' : ']');
    else if (lo)
        snprintf(out, size, "must be %s %.10g", p->min_open ? ">" : ">=", p->min);
    else if (hi)
        snprintf(out, size, "must be %s %.10g", p->max_open ? "<" : "<=", p->max);
    else
        snprintf(out, size, "must be finite");
}

/* A float field is compared with its bounds rounded to float, as the
 * value itself was (1e-12f < 1e-12 in double). */
static int sp__within(const sp_param_info *p, double v)
{
    int f = p->type == SP_PARAM_FLOAT || p->type == SP_PARAM_FLOAT3;
    double lo = f && isfinite(p->min) ? (double)(float)p->min : p->min;
    double hi = f && isfinite(p->max) ? (double)(float)p->max : p->max;
    if (p->min_open ? !(v > lo) : !(v >= lo)) return 0;
    if (p->max_open ? !(v < hi) : !(v <= hi)) return 0;
    return 1;
}

static const sp__param *sp__row(const char *desc, const char *name)
{
    for (int i = 0; i < SP__PARAM_COUNT; ++i)
        if (!strcmp(sp__table[i].info.desc, desc) && !strcmp(sp__table[i].info.name, name)) return &sp__table[i];
    return NULL;
}

sp_result sp__param_check_value(const char *desc, const char *name, double v)
{
    const sp__param *p = sp__row(desc, name);
    if (!p) return sp__fail(SP_ERR_INVALID_ARGUMENT, "%s.%s: not in the parameter table", desc, name);
    char bound[96];
    sp__bound_text(&p->info, bound, sizeof bound);
    if (isnan(v) || (p->info.type != SP_PARAM_INT && p->info.type != SP_PARAM_UINT && !isfinite(v)))
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "%s%s = %g: must be finite", p->prefix, name, v);
    if (!sp__within(&p->info, v)) return sp__fail(SP_ERR_OUT_OF_RANGE, "%s%s = %.9g: %s", p->prefix, name, v, bound);
    return SP_OK;
}

sp_result sp__params_check(const char *desc, const void *s)
{
    char bound[96];
    for (int i = 0; i < SP__PARAM_COUNT; ++i) {
        const sp__param *p = &sp__table[i];
        if (strcmp(p->info.desc, desc)) continue;
        const char *at = (const char *)s + p->offset;
        sp__bound_text(&p->info, bound, sizeof bound);
        if (p->info.type == SP_PARAM_INT || p->info.type == SP_PARAM_UINT) {
            double v = p->info.type == SP_PARAM_INT ? (double)*(const int *)at : (double)*(const uint32_t *)at;
            if (!sp__within(&p->info, v))
                return sp__fail(SP_ERR_OUT_OF_RANGE, "%s%s = %.0f: %s", p->prefix, p->info.name, v, bound);
            continue;
        }
        int n = p->info.type == SP_PARAM_FLOAT3 ? 3 : 1;
        const float *v = (const float *)at;
        for (int k = 0; k < n; ++k) {
            char name[80];
            if (n == 3) snprintf(name, sizeof name, "%s%s[%d]", p->prefix, p->info.name, k);
            else snprintf(name, sizeof name, "%s%s", p->prefix, p->info.name);
            if (!isfinite(v[k]))
                return sp__fail(SP_ERR_INVALID_ARGUMENT, "%s = %g: must be finite", name, (double)v[k]);
            if (!sp__within(&p->info, v[k]))
                return sp__fail(SP_ERR_OUT_OF_RANGE, "%s = %g: %s", name, (double)v[k], bound);
        }
    }
    return SP_OK;
}

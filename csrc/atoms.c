/*
 * atoms.c - SPH fluid atoms after Mueller et al. 2003, thesis section 2.
 *
 * One step (thesis Figure 10):
 *   (0) density      rho_i = sum_j m W_poly6(x_i - x_j, h)            Eq 14, 19
 *       pressure     p_i   = k (rho_i - rho0)                          Eq 4
 *   (1) force density
 *       f_pressure   = -sum_j m (p_i + p_j) / (2 rho_j) grad W_spiky   Eq 16, 20
 *       f_viscosity  = mu sum_j m (v_j - v_i) / rho_j lapl W_visc      Eq 17, 21
 *   (2) acceleration a_i = f_i / rho_i (+ external accelerations)       Eq 3
 *   (3) integration  v += a dt; x += v_old dt (EULER, Eq 22) or
 *                    x += v_new dt (SEMI_IMPLICIT)
 * then the speed clamp (max_speed), walls and the bullet.
 *
 * Neighbours come from a uniform grid of cell = h (atoms_grid.c): counting
 * sort by cell every step over the atoms' bounding box (hashed when the box
 * is sparse, so the extent is unbounded), 27-cell scan; linear in the atom
 * count (10^5 atoms at rest density: about 190 ms a step at -O2 on one core
 * with the default mass 1.75, about 41 atoms within h; 70 ms at mass 8.3).
 *
 * Time-step bound (sp_atoms_max_dt, DEVIATIONS N-ATOMS-2): the equation of
 * state p = k (rho - rho0) has speed of sound c_s = sqrt(dp/drho) = sqrt(k),
 * so the CFL-like condition dt <= 0.4 h / c_s; and the explicit viscous
 * limit dt <= 0.125 h^2 / nu with kinematic viscosity nu = mu / rho0.
 *   max_dt = min(0.4 h / sqrt(k), 0.125 h^2 rho0 / mu).
 * The defaults (h 7, k 20, rho0 0.05, mu 0.5) give min(0.626, 0.6125) =
 * 0.6125: dt = 0.05 is well inside. The bound is necessary, not sufficient:
 * max_speed still clamps what an unlucky start (overlapping atoms, a huge
 * density) would produce.
 */
#include "internal.h"
#include "atoms_grid.h"

#include <float.h>
#include <stdlib.h>
#include <string.h>

#define SP_PI 3.14159265358979323846

/* Default mass per atom (N-ATOMS-1). The thesis gives none. 1.75 makes the
 * 100 default atoms at rho0 = 0.05 (harness/surfpart/atoms.py default_rest_atoms)
 * cover the unique grid cells of the thesis' Tables 1-4 (1807 at cell 1.5,
 * Table 1: 1704-1807), and reads 3.7.1's "average distance between two fluid
 * atoms has been measured to be 4.8 units" as the mean over pairs closer than h = 7 (4.95, seed 0). The
 * mean nearest-neighbour distance is then about 1.0-1.2: the atoms pair up
 * (the nearest-neighbour reading, 4.8, needed mass 8.3 and a blob of 3.6x
 * the thesis' cells). */
#define SP_ATOMS_DEFAULT_MASS 1.75f

/* ---------------------------------------------------------------- kernels */

/* Normalisation constants of Eq 19-21 for one h (computed once per object). */
typedef struct {
    double h, h2, poly6, spiky_grad, visc_lapl;
} sp__kernels;

static sp__kernels kernels_for(double h)
{
    sp__kernels k;
    k.h = h;
    k.h2 = h * h;
    k.poly6 = sp__kernel_norm(SP_KERNEL_POLY6, h);  /* Eq 19 */
    k.spiky_grad = -45.0 / (SP_PI * pow(h, 6));     /* d/dr of Eq 20 */
    k.visc_lapl = 45.0 / (SP_PI * pow(h, 6));       /* Laplacian of Eq 21 */
    return k;
}

/* Eq 19: W_poly6(r) = 315 / (64 pi h^9) (h^2 - r^2)^3, given r^2. */
static inline double w_poly6(const sp__kernels *k, double r2)
{
    if (r2 > k->h2) return 0.0;
    double d = k->h2 - r2;
    return k->poly6 * d * d * d;
}

/* Eq 20: W_potential (spiky) = 15 / (pi h^3) (1 - r/h)^3 = 15 / (pi h^6)
 * (h - r)^3; its gradient is -45 / (pi h^6) (h - r)^2 r_vec / r. Returned:
 * the scalar s with grad W = s * r_vec, defined 0 at r = 0 (2.3.1). */
static inline double grad_spiky_scale(const sp__kernels *k, double r)
{
    if (r <= 0.0 || r >= k->h) return 0.0;
    double d = k->h - r;
    return k->spiky_grad * d * d / r;
}

/* Eq 21: the Laplacian of W_viscosity is 45 / (pi h^6) (h - r). */
static inline double lapl_visc(const sp__kernels *k, double r)
{
    if (r >= k->h) return 0.0;
    return k->visc_lapl * (k->h - r);
}

struct sp_atoms {
    sp_atoms_desc d;
    int n;
    double time;    /* simulated time, for the bullet's position */
    float *x, *v;   /* 3n each */
    float *rho, *p; /* n each */
    float *f;       /* 3n: SPH force density of the last evaluation */
    double *rho_s, *p_s, *v_s; /* n, n, 3n: the same in the grid's sorted order */
    sp__kernels k;
    sp__grid grid;
    sp_atoms_stats stats;
};

/* ---------------------------------------------------------------- desc */

void sp_atoms_desc_defaults(sp_atoms_desc *d)
{
    if (!d) return;
    if (d->kernel_radius == 0.0f) d->kernel_radius = 7.0f;
    if (d->rest_density == 0.0f) d->rest_density = 0.05f;
    if (d->mass == 0.0f) d->mass = SP_ATOMS_DEFAULT_MASS;
    if (d->stiffness == 0.0f) d->stiffness = 20.0f;
    if (d->viscosity == 0.0f) d->viscosity = 0.5f;
    if (d->dt == 0.0f) d->dt = 0.05f;
    if (d->gravity[0] == 0.0f && d->gravity[1] == 0.0f && d->gravity[2] == 0.0f)
        d->gravity[1] = -9.8f;
    if (d->wall_stiffness == 0.0f) d->wall_stiffness = 50.0f;
    if (d->bullet_radius == 0.0f) d->bullet_radius = 2.0f;
    if (d->max_speed == 0.0f) d->max_speed = 100.0f;
}

static float max_dt_resolved(const sp_atoms_desc *d)
{
    double h = d->kernel_radius, bound = DBL_MAX;
    if (d->stiffness > 0.0f) bound = fmin(bound, 0.4 * h / sqrt((double)d->stiffness));
    if (d->viscosity > 0.0f)
        bound = fmin(bound, 0.125 * h * h * (double)d->rest_density / (double)d->viscosity);
    return bound >= (double)FLT_MAX ? FLT_MAX : (float)bound;
}

float sp_atoms_max_dt(const sp_atoms_desc *desc)
{
    if (!desc) return 0.0f;
    sp_atoms_desc d = *desc;
    sp_atoms_desc_defaults(&d);
    return max_dt_resolved(&d);
}

static sp_result validate_desc(const sp_atoms_desc *d)
{
    SP_TRY(sp__params_check("sp_atoms_desc", d));
    unsigned known = SP_ATOMS_SPH | SP_ATOMS_GRAVITY | SP_ATOMS_WALLS | SP_ATOMS_BULLET;
    if (d->effects & ~known)
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "desc.effects = 0x%x: unknown bits 0x%x (known 0x%x)",
                        d->effects, d->effects & ~known, known);
    float mdt = max_dt_resolved(d);
    if (d->dt > mdt)
        return sp__fail(SP_ERR_OUT_OF_RANGE,
                        "desc.dt = %g: must be <= max_dt = %g (min(0.4 h / sqrt(k), 0.125 h^2 rho0 / mu))",
                        d->dt, mdt);
    if (d->integrator != SP_INTEGRATOR_EULER && d->integrator != SP_INTEGRATOR_SEMI_IMPLICIT)
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "desc.integrator = %d: must be 0 (EULER) or 1 (SEMI_IMPLICIT)",
                        d->integrator);
    if (d->effects & SP_ATOMS_WALLS)
        for (int k = 0; k < 3; ++k)
            if (!(d->box_min[k] < d->box_max[k]))
                return sp__fail(SP_ERR_OUT_OF_RANGE,
                                "desc.box_min[%d] = %g: must be < box_max[%d] = %g with SP_ATOMS_WALLS", k,
                                d->box_min[k], k, d->box_max[k]);
    return SP_OK;
}

static sp_result check_state(const char *what, const float *v, int n)
{
    for (int i = 0; i < n; ++i)
        if (!sp__all_finite(v + 3 * (size_t)i, 3))
            return sp__fail(SP_ERR_INVALID_ARGUMENT, "%s[%d] = (%g, %g, %g): must be finite (first bad index %d)",
                            what, i, v[3 * i], v[3 * i + 1], v[3 * i + 2], i);
    return SP_OK;
}

/* ---------------------------------------------------------------- lifetime */

void sp_atoms_destroy(sp_atoms *a)
{
    if (!a) return;
    sp__grid_free(&a->grid);
    free(a->x);
    free(a->v);
    free(a->rho);
    free(a->p);
    free(a->f);
    free(a->rho_s);
    free(a->p_s);
    free(a->v_s);
    free(a);
}

sp_result sp_atoms_create(const sp_atoms_desc *desc, const float *positions, const float *velocities,
                          sp_atoms **out)
{
    SP_CHECK_PTR(out);
    *out = NULL;
    SP_CHECK_PTR(desc);
    SP_CHECK_PTR(positions);
    sp_atoms_desc d = *desc;
    sp_atoms_desc_defaults(&d);
    SP_TRY(validate_desc(&d));
    size_t n = (size_t)d.count;
    SP_TRY(check_state("positions", positions, d.count));
    if (velocities) SP_TRY(check_state("velocities", velocities, d.count));

    sp_atoms *a = calloc(1, sizeof *a);
    if (!a) return sp__fail(SP_ERR_OUT_OF_MEMORY, "sp_atoms_create: %zu atoms", n);
    a->d = d;
    a->n = d.count;
    a->k = kernels_for(d.kernel_radius);
    a->x = malloc(3 * n * sizeof(float));
    a->v = calloc(3 * n, sizeof(float));
    a->rho = calloc(n, sizeof(float));
    a->p = calloc(n, sizeof(float));
    a->f = calloc(3 * n, sizeof(float));
    a->rho_s = malloc(n * sizeof(double));
    a->p_s = malloc(n * sizeof(double));
    a->v_s = malloc(3 * n * sizeof(double));
    if (!a->x || !a->v || !a->rho || !a->p || !a->f || !a->rho_s || !a->p_s || !a->v_s ||
        sp__grid_init(&a->grid, d.count) != 0) {
        sp_atoms_destroy(a);
        return sp__fail(SP_ERR_OUT_OF_MEMORY, "sp_atoms_create: %zu atoms", n);
    }
    memcpy(a->x, positions, 3 * n * sizeof(float));
    if (velocities) memcpy(a->v, velocities, 3 * n * sizeof(float));
    *out = a;
    return SP_OK;
}

/* ---------------------------------------------------------------- SPH */

/* Below this many atoms the sums run on the calling thread alone. */
#define SP_ATOMS_THREAD_MIN 2048

/* The shares of the per-atom sums (csrc/parallel.c): share t of T takes the
 * t-th of T equal ranges of the grid's sorted order and writes only its own
 * atoms, so the sums are the same bit for bit at any number of threads. */
typedef struct {
    sp_atoms *a;
    int64_t tested[SP__MAX_THREADS], within[SP__MAX_THREADS];
} sp__atoms_share;

static int atoms_threads(const sp_atoms *a)
{
    return a->n < SP_ATOMS_THREAD_MIN ? 1 : sp__cpu_threads(a->d.threads);
}

static void density_share(void *arg, int t, int T)
{
    sp__atoms_share *sh = arg;
    sp_atoms *a = sh->a;
    const sp__grid *g = &a->grid;
    int r[54];
    int64_t tested = 0, within = 0;
    double hh = (double)a->d.kernel_radius * a->d.kernel_radius;
    int k0 = (int)((int64_t)a->n * t / T), k1 = (int)((int64_t)a->n * (t + 1) / T);
    for (int k = k0; k < k1; ++k) {
        const double *xk = g->pos + 3 * (size_t)k;
        double sum = 0.0;
        int nr = sp__grid_ranges(g, k, r);
        for (int q = 0; q < nr; ++q) {
            tested += r[2 * q + 1] - r[2 * q];
            for (int s = r[2 * q]; s < r[2 * q + 1]; ++s) {
                const double *xs = g->pos + 3 * (size_t)s;
                double d0 = xk[0] - xs[0], d1 = xk[1] - xs[1], d2 = xk[2] - xs[2];
                double rr = d0 * d0 + d1 * d1 + d2 * d2;
                within += rr < hh;
                sum += w_poly6(&a->k, rr); /* 0 beyond h */
            }
        }
        double rho = a->d.mass * sum;
        a->rho_s[k] = rho;
        a->p_s[k] = a->d.stiffness * (rho - a->d.rest_density); /* Eq 4 */
        a->rho[g->order[k]] = rho < FLT_MAX ? (float)rho : FLT_MAX; /* stays finite */
        a->p[g->order[k]] = (float)a->p_s[k];
    }
    sh->tested[t] = tested;
    sh->within[t] = within;
}

/* Eq 14 for every atom: rho_i = sum over all j within h, self included, of
 * m W_poly6(x_i - x_j). Works in the grid's sorted order (slot k); rho_s and
 * the result rho are by slot and by atom. */
static void evaluate_density(sp_atoms *a)
{
    sp__grid_build(&a->grid, a->x, a->d.kernel_radius);
    sp__atoms_share sh = {.a = a};
    int T = atoms_threads(a);
    sp__parallel(T, density_share, &sh);
    a->stats.density_evaluations++;
    for (int t = 0; t < T; ++t) {
        a->stats.pairs_tested += sh.tested[t];
        a->stats.pairs_within_h += sh.within[t];
    }
}

static void force_share(void *arg, int t, int T)
{
    sp__atoms_share *sh = arg;
    sp_atoms *a = sh->a;
    const sp__grid *g = &a->grid;
    const double m = a->d.mass, mu = a->d.viscosity;
    int k0 = (int)((int64_t)a->n * t / T), k1 = (int)((int64_t)a->n * (t + 1) / T);
    int r[54];
    for (int k = k0; k < k1; ++k) {
        const double *xk = g->pos + 3 * (size_t)k, *vk = a->v_s + 3 * (size_t)k;
        double pk = a->p_s[k], f[3] = {0, 0, 0};
        int nr = sp__grid_ranges(g, k, r);
        for (int q = 0; q < nr; ++q)
            for (int s = r[2 * q]; s < r[2 * q + 1]; ++s) {
                if (s == k) continue;
                const double *xs = g->pos + 3 * (size_t)s, *vs = a->v_s + 3 * (size_t)s;
                double d[3] = {xk[0] - xs[0], xk[1] - xs[1], xk[2] - xs[2]};
                double r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                if (r2 >= a->k.h2) continue;
                double dist = sqrt(r2), rhos = a->rho_s[s];
                /* Eq 16: -m (p_i + p_j) / (2 rho_j) grad W_spiky(x_i - x_j),
                 * the gradient 0 at r = 0 (coincident atoms) */
                double sp = -m * (pk + a->p_s[s]) / (2.0 * rhos) * grad_spiky_scale(&a->k, dist);
                /* Eq 17: mu m (v_j - v_i) / rho_j lapl W_viscosity(r) */
                double sv = mu * m / rhos * lapl_visc(&a->k, dist);
                for (int c = 0; c < 3; ++c) f[c] += sp * d[c] + sv * (vs[c] - vk[c]);
            }
        float *out = a->f + 3 * (size_t)g->order[k];
        for (int c = 0; c < 3; ++c) out[c] = (float)f[c];
    }
}

/* Steps (0) and (1) of Figure 10: densities, pressures and the SPH force
 * density f_i = f_pressure + f_viscosity of every atom (into a->f). */
static void evaluate_sph(sp_atoms *a)
{
    evaluate_density(a);
    const sp__grid *g = &a->grid;
    for (int k = 0; k < a->n; ++k) {
        const float *v = a->v + 3 * (size_t)g->order[k];
        for (int c = 0; c < 3; ++c) a->v_s[3 * (size_t)k + c] = v[c];
    }
    sp__atoms_share sh = {.a = a};
    sp__parallel(atoms_threads(a), force_share, &sh);
}

/* ---------------------------------------------------------------- step */

/* A double as a finite float: NaN becomes 0, beyond +-FLT_MAX is clamped.
 * Accepted inputs can still overflow float in an update (a wall 3e38 away
 * gives an acceleration of 1e40); the state must stay finite whatever
 * happens (found by tests/study/test_fuzz_api.py). */
static float finite_f(double v)
{
    if (v != v) return 0.0f;
    if (v > FLT_MAX) return FLT_MAX;
    if (v < -FLT_MAX) return -FLT_MAX;
    return (float)v;
}

static void clamp_speed_d(double *v, double vmax)
{
    for (int j = 0; j < 3; ++j)
        if (!isfinite(v[j])) v[j] = v[j] != v[j] ? 0.0 : (v[j] > 0 ? vmax : -vmax);
    double s2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
    if (s2 > vmax * vmax) {
        double k = vmax / sqrt(s2);
        for (int j = 0; j < 3; ++j) v[j] *= k;
    }
}

static void clamp_speed(float *v, double vmax)
{
    double w[3] = {v[0], v[1], v[2]};
    clamp_speed_d(w, vmax);
    for (int j = 0; j < 3; ++j) v[j] = finite_f(w[j]);
}

static void step_once(sp_atoms *a)
{
    const sp_atoms_desc *d = &a->d;
    int sph = (d->effects & SP_ATOMS_SPH) != 0;
    double dt = d->dt;
    if (sph) evaluate_sph(a);
    else evaluate_density(a);
    for (int i = 0; i < a->n; ++i) {
        float *x = a->x + 3 * i, *v = a->v + 3 * i;
        double acc[3] = {0, 0, 0};
        /* Eq 3: a = f / rho (the self term keeps rho >= m W(0) > 0) */
        if (sph && a->rho[i] > 0.0f) /* rho underflows to 0 only for absurd masses or radii */
            for (int k = 0; k < 3; ++k) acc[k] = a->f[3 * i + k] / (double)a->rho[i];
        if (d->effects & SP_ATOMS_GRAVITY)
            for (int k = 0; k < 3; ++k) acc[k] += d->gravity[k];
        if (d->effects & SP_ATOMS_WALLS)
            /* penalty walls (N-ATOMS-3): a spring of wall_stiffness per unit
             * of penetration, pushing back inside the box */
            for (int k = 0; k < 3; ++k) {
                if (x[k] < d->box_min[k]) acc[k] += d->wall_stiffness * (d->box_min[k] - x[k]);
                if (x[k] > d->box_max[k]) acc[k] -= d->wall_stiffness * (x[k] - d->box_max[k]);
            }
        double vold[3] = {v[0], v[1], v[2]}, vnew[3];
        for (int k = 0; k < 3; ++k) vnew[k] = vold[k] + acc[k] * dt; /* Eq 22, v */
        clamp_speed_d(vnew, d->max_speed);
        const double *vx = d->integrator == SP_INTEGRATOR_EULER ? vold : vnew;
        for (int k = 0; k < 3; ++k) {
            v[k] = finite_f(vnew[k]);
            x[k] = finite_f(x[k] + vx[k] * dt); /* Eq 22, x */
        }
        if (d->effects & SP_ATOMS_WALLS)
            /* damping of the normal component while outside and moving out */
            for (int k = 0; k < 3; ++k)
                if ((x[k] < d->box_min[k] && v[k] < 0.0f) || (x[k] > d->box_max[k] && v[k] > 0.0f))
                    v[k] *= 0.5f;
    }
    a->time += dt;
    if (d->effects & SP_ATOMS_BULLET) {
        /* The bullet: a sphere at bullet_position + bullet_velocity t. Atoms
         * inside are projected onto its surface and get at least its normal
         * velocity (N-ATOMS-4). */
        double c[3], R = d->bullet_radius;
        for (int k = 0; k < 3; ++k) c[k] = d->bullet_position[k] + d->bullet_velocity[k] * a->time;
        for (int i = 0; i < a->n; ++i) {
            float *x = a->x + 3 * i, *v = a->v + 3 * i;
            double r[3] = {x[0] - c[0], x[1] - c[1], x[2] - c[2]};
            double dist = sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
            if (dist >= R) continue;
            double nrm[3];
            if (dist > 1e-12 * R) {
                for (int k = 0; k < 3; ++k) nrm[k] = r[k] / dist;
            } else { /* at the centre: out along the bullet's motion, else +y */
                double bv = sqrt(d->bullet_velocity[0] * (double)d->bullet_velocity[0] +
                                 d->bullet_velocity[1] * (double)d->bullet_velocity[1] +
                                 d->bullet_velocity[2] * (double)d->bullet_velocity[2]);
                for (int k = 0; k < 3; ++k) nrm[k] = bv > 0 ? d->bullet_velocity[k] / bv : (k == 1);
            }
            double vn = 0, bn = 0;
            for (int k = 0; k < 3; ++k) {
                x[k] = (float)(c[k] + R * nrm[k]);
                vn += v[k] * nrm[k];
                bn += d->bullet_velocity[k] * nrm[k];
            }
            if (vn < bn)
                for (int k = 0; k < 3; ++k) v[k] = (float)(v[k] + (bn - vn) * nrm[k]);
            clamp_speed(v, d->max_speed);
        }
    }
}

sp_result sp_atoms_step(sp_atoms *a, int steps)
{
    SP_CHECK_PTR(a);
    if (steps < 0) return sp__fail(SP_ERR_OUT_OF_RANGE, "steps = %d: must be >= 0", steps);
    for (int s = 0; s < steps; ++s) step_once(a);
    return SP_OK;
}

sp_result sp_atoms_get_stats(sp_atoms *a, sp_atoms_stats *out)
{
    SP_CHECK_PTR(a);
    SP_CHECK_PTR(out);
    *out = a->stats;
    return SP_OK;
}

sp_result sp_atoms_get(sp_atoms *a, float *positions, float *velocities, float *densities)
{
    SP_CHECK_PTR(a);
    size_t n = (size_t)a->n;
    if (positions) memcpy(positions, a->x, 3 * n * sizeof(float));
    if (velocities) memcpy(velocities, a->v, 3 * n * sizeof(float));
    if (densities) {
        evaluate_density(a); /* Eq 14 at the current positions */
        memcpy(densities, a->rho, n * sizeof(float));
    }
    return SP_OK;
}

sp_result sp_atoms_set(sp_atoms *a, const float *positions, const float *velocities)
{
    SP_CHECK_PTR(a);
    if (positions) SP_TRY(check_state("positions", positions, a->n));
    if (velocities) SP_TRY(check_state("velocities", velocities, a->n));
    size_t n = (size_t)a->n;
    if (positions) memcpy(a->x, positions, 3 * n * sizeof(float));
    if (velocities) memcpy(a->v, velocities, 3 * n * sizeof(float));
    return SP_OK;
}

sp_result sp_atoms_sph_forces(sp_atoms *a, float *forces)
{
    SP_CHECK_PTR(a);
    SP_CHECK_PTR(forces);
    evaluate_sph(a);
    memcpy(forces, a->f, 3 * (size_t)a->n * sizeof(float));
    return SP_OK;
}

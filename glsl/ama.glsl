// ama.glsl - the Adaptive Monopole Approximation (thesis 3.8.4, Eq 54-55)
// for one neighbour cell of a surface particle (SP_APPROX 1; included by
// constraint.frag, which defines sp_add_term).
//
// The cell's n atoms (record texel 1) are taken as spread evenly over its
// grid cell, volume V_gc = s^3 (u_cell_volume). The particle's sphere
// (radius r = h) meets the "grid cell sphere" (centre: the grid cell's centre,
// record texel 0; radius R = u_sphere_radius) in a lens at distance d:
//   V(d)  = pi (r + R - d)^2 (d + 2 (r + R) - 3 (r - R)^2 / d) / 12      lens volume
//           (R = r: pi (4r + d)(2r - d)^2 / 12, Eq 54 corrected: DEVIATIONS E-5)
//   N_ia  = n V / V_gc                                                  Eq 55
// SP_AMA_KERNEL 0 (3.8.4 as printed): one atom of mass N_ia at the lens'
//   centroid, t = d V2 / V from the particle (V2: the grid cell sphere's cap;
//   t = d / 2 for R = r, the midpoint of 3.8.4): F = c N_ia W(t);
// SP_AMA_KERNEL 1 (N-AMA-3): the same mass spread over the lens,
//   F = c n / V_gc * integral over the lens of W(|a - p|) da, a 1D integral of
//   a polynomial (exact with 5-point Gauss-Legendre).
// F depends on d only: its gradient is -u dF/dd, u = (g - p) / d (N-AMA-2),
// with dV/dd = -pi ac^2 (the intersection disc) and
// dt/dd = V2 / V + pi ac^2 (t - x1) / V; SP_AMA_FIXED_GRADIENT 1 instead
// takes the gradient of a fixed atom at the centroid, -c N_ia W'(t) u.
// The term moves with the cell's average velocity (3.8.4): F^q.q' gets
// -grad . v and Eq 38 the weight |grad|. Distances in float; the cap
// heights and the circle radius are written in factored form (no
// cancellation near d = r + R).
#ifndef SP_AMA_GLSL
#define SP_AMA_GLSL
#if SP_APPROX == 1
// cell_records.glsl: included before this file by constraint.frag (the
// loader includes a file once per program, whatever #if it sits in)

#ifndef SP_AMA_KERNEL
#define SP_AMA_KERNEL 0
#endif
#ifndef SP_AMA_FIXED_GRADIENT
#define SP_AMA_FIXED_GRADIENT 0
#endif

uniform float u_sphere_radius;  // R
uniform float u_cell_volume;    // V_gc = s^3

// The lens of spheres r (at the particle) and R at distance d: volume V, its
// centroid's distance t from the particle, dV/dd, dt/dd.
void sp_lens(float d, float r, float R, out float V, out float t, out float dV, out float dt)
{
    V = 0.0; t = 0.0; dV = 0.0; dt = 0.0;
    float a = r + R;
    if (d >= a) return;
    if (d <= abs(r - R)) {          // one ball inside the other
        float m = min(r, R);
        V = 4.0 / 3.0 * SP_PI * m * m * m;
        if (R < r) { t = d; dt = 1.0; }
        return;
    }
    float e = a - d;
    float h1 = e * (R + d - r) / (2.0 * d);         // cap of the particle's ball, r - x1
    float h2 = e * (r + d - R) / (2.0 * d);         // cap of the cell sphere, R - x2
    float V1 = SP_PI * h1 * h1 * (3.0 * r - h1) / 3.0;
    float V2 = SP_PI * h2 * h2 * (3.0 * R - h2) / 3.0;
    V = V1 + V2;
    float x1 = r - h1;
    float ac2 = h1 * (2.0 * r - h1);                // r^2 - x1^2
    t = d * V2 / V;
    dV = -SP_PI * ac2;
    dt = V2 / V + SP_PI * ac2 * (t - x1) / V;
}

float sp_kernel_r(float x, float h) { return sp_surface_w(vec3(x, 0.0, 0.0), h); }
float sp_kernel_dr(float x, float h) { return sp_surface_grad(vec3(x, 0.0, 0.0), h).x; }

// Integral over the lens of W(|a - p|, h) da, and its d-derivative.
void sp_lens_kernel(float d, float r, float R, float h, out float I, out float dI)
{
    const float gx[5] = float[5](-0.9061798459386640, -0.5384693101056831, 0.0,
                                 0.5384693101056831, 0.9061798459386640);
    const float gw[5] = float[5](0.2369268850561891, 0.4786286704993665, 0.5688888888888889,
                                 0.4786286704993665, 0.2369268850561891);
    I = 0.0; dI = 0.0;
    float b = min(r, max(R - d, 0.0));             // spheres around p inside the cell sphere
    if (b > 0.0)
        for (int k = 0; k < 5; ++k) {
            float x = 0.5 * b * (gx[k] + 1.0);
            I += 0.5 * b * gw[k] * sp_kernel_r(x, h) * 4.0 * SP_PI * x * x;
        }
    float lo = abs(d - R), hi = min(r, d + R);     // spheres cutting it
    if (hi > lo && d > 0.0)
        for (int k = 0; k < 5; ++k) {
            float x = lo + 0.5 * (hi - lo) * (gx[k] + 1.0);
            float w = 0.5 * (hi - lo) * gw[k] * sp_kernel_r(x, h);
            float q = (R - x + d) * (R + x - d);     // R^2 - (x - d)^2
            I += w * SP_PI * x * q / d;
            dI += w * SP_PI * x * (2.0 * (x - d) / d - q / (d * d));
        }
}

void sp_visit_approx_cell(vec3 p, vec3 cell, float key, vec4 entry)
{
    vec4 t0;                               // (grid cell centre, key)
    float rec = sp_find_record(key, entry, t0);
    if (rec < 0.0) return;
    vec4 t1 = sp_record_texel(rec, 1.0);   // (velocity, count)
    vec3 dv = t0.xyz - p;
    float d = length(dv);
    vec3 u = d > 0.0 ? dv / d : vec3(0.0);
    float r = u_radius, R = u_sphere_radius;
    float F, dF;
#if SP_AMA_KERNEL == 1
    float I, dI;
    sp_lens_kernel(d, r, R, u_radius, I, dI);
    if (I <= 0.0) return;
    F = u_scale * t1.w / u_cell_volume * I;
    dF = u_scale * t1.w / u_cell_volume * dI;
    vec3 g = -u * dF;
#else
    float V, t, dV, dt;
    sp_lens(d, r, R, V, t, dV, dt);
    if (V <= 0.0) return;
    float N = t1.w * V / u_cell_volume;                 // Eq 55
    float W = sp_kernel_r(t, u_radius), dW = sp_kernel_dr(t, u_radius);
    F = u_scale * N * W;
#if SP_AMA_FIXED_GRADIENT
    vec3 g = -u_scale * N * dW * u;
#else
    dF = u_scale * t1.w / u_cell_volume * (dV * W + V * dW * dt);
    vec3 g = -u * dF;
#endif
#endif
    sp_add_term(F, g, t1.xyz);
}

#endif
#endif

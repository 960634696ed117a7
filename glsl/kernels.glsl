// kernels.glsl - the smoothing kernels of section 2.3 and their gradients,
// shared by every pass that evaluates an SPH sum. All take the offset
// d = x - a (x the evaluation point, a the kernel centre) and the radius h,
// and return 0 outside the support (Eq 9). Gradients are defined as 0 at
// d = 0 (2.3.1), so coincident points never divide by zero.

const float SP_PI = 3.14159265358979;

// Powers by multiplication: GLSL's pow() is exp2(log2()), less exact.
float sp_pow6(float h) { float h3 = h * h * h; return h3 * h3; }
float sp_pow9(float h) { float h3 = h * h * h; return h3 * h3 * h3; }

// W_poly6, Eq 19: 315 / (64 pi h^9) (h^2 - r^2)^3.
float sp_poly6(vec3 d, float h)
{
    float q = h * h - dot(d, d);
    if (q <= 0.0) return 0.0;
    return 315.0 / (64.0 * SP_PI * sp_pow9(h)) * q * q * q;
}

// grad W_poly6 = -6 * 315 / (64 pi h^9) (h^2 - r^2)^2 d: no division by r,
// so it is 0 at d = 0 by itself.
vec3 sp_poly6_grad(vec3 d, float h)
{
    float q = h * h - dot(d, d);
    if (q <= 0.0) return vec3(0.0);
    return (-6.0 * 315.0 / (64.0 * SP_PI * sp_pow9(h)) * q * q) * d;
}

// W_spiky, Example 1 (the shape of W_potential, Eq 20): 15 / (pi h^6) (h - r)^3.
float sp_spiky(vec3 d, float h)
{
    float r = length(d);
    if (r >= h) return 0.0;
    float q = h - r;
    return 15.0 / (SP_PI * sp_pow6(h)) * q * q * q;
}

// grad W_spiky = -3 * 15 / (pi h^6) (h - r)^2 d / r, and 0 at r = 0 (2.3.1).
vec3 sp_spiky_grad(vec3 d, float h)
{
    float r = length(d);
    if (r >= h || r <= 0.0) return vec3(0.0);
    float q = h - r;
    return (-45.0 / (SP_PI * sp_pow6(h)) * q * q / r) * d;
}

// The kernel of the implicit function (Eq 43), chosen at compile time by
// SP_SURFACE_KERNEL: 0 = poly6 (default), 1 = spiky.
#ifndef SP_SURFACE_KERNEL
#define SP_SURFACE_KERNEL 0
#endif
float sp_surface_w(vec3 d, float h)
{
#if SP_SURFACE_KERNEL == 1
    return sp_spiky(d, h);
#else
    return sp_poly6(d, h);
#endif
}
vec3 sp_surface_grad(vec3 d, float h)
{
#if SP_SURFACE_KERNEL == 1
    return sp_spiky_grad(d, h);
#else
    return sp_poly6_grad(d, h);
#endif
}

// multipole.glsl - the multipole expansion of Appendix A (Eq 56-75) for one
// neighbour cell of a surface particle (SP_APPROX 2; included by
// constraint.frag, which defines sp_add_term). The kernel is Eq 59's
// K = 1 / |x - a| (not a smoothing kernel, 3.8.3); the own cell is summed
// atom by atom with the same kernel in constraint.frag.
//
// Record texel 2 holds the cell's expansion centre o and rho = max |a - o|
// (the atoms' bounding sphere about o). Figure 40's condition, every atom
// closer to o than the particle, is |x - o| > rho; there the series of
// Eq 63-64 converges (|v| = |a - o| / |x - o| < 1) and the expansion is used
// up to SP_MP_ORDER (0 monopole, 1 dipole, 2 quadrupole: 1, 4, 9 real values
// of Eq 74 in record texels 3 (one texel for orders 0 and 1) and 3-5 (three
// texels for order 2), Eq 75). Where the condition fails the cell's atoms
// are read instead (SP_MP_FALLBACK 1), or the divergent expansion is used
// anyway (SP_MP_FALLBACK 0, to show what 3.8.3 warns of). With y = x - o,
// r = max(|y|, u_min_distance) and Y_s^t normalised for Eq 69 (N-MP-2),
//   f = M00 / r + D.y / r^3 + y^T Q y / r^5,
//   D = (sqrt2 Re M11, -sqrt2 Im M11, M10)                        (the dipole)
//   Q = [[-M20/2 + 2k Re M22, -2k Im M22, j Re M21],
//        [-2k Im M22, -M20/2 - 2k Re M22, -j Im M21],
//        [j Re M21, -j Im M21, M20]],  k = sqrt(3/8), j = sqrt(3/2)
// (the real form of sum_s sum_t M_s^t Y_s^t(y) / |y|^(s+1): each t > 0 term
// with its conjugate t < 0 partner), and
//   grad f = -M00 y / r^3 + D / r^3 - 3 (D.y) y / r^5 + 2 Q y / r^5 - 5 (y^T Q y) y / r^7.
#ifndef SP_MULTIPOLE_GLSL
#define SP_MULTIPOLE_GLSL
#if SP_APPROX == 2
// cell_records.glsl: included before this file by constraint.frag (the
// loader includes a file once per program, whatever #if it sits in)

#ifndef SP_MP_ORDER
#define SP_MP_ORDER 2
#endif
#ifndef SP_MP_FALLBACK
#define SP_MP_FALLBACK 1
#endif

void sp_visit_approx_cell(vec3 p, vec3 cell, float key, vec4 entry)
{
    vec4 t0;
    float rec = sp_find_record(key, entry, t0);
    if (rec < 0.0) return;
    vec4 t1 = sp_record_texel(rec, 1.0);   // (average velocity, count)
    vec4 t2 = sp_record_texel(rec, 2.0);   // (o, rho)
    vec3 y = p - t2.xyz;
    float ry = length(y);
#if SP_MP_FALLBACK
    if (!(ry > t2.w)) {                    // Figure 40's condition fails: the atoms
#if SP_COUNT_LOOKUPS
        g_lookups.w += 1.0;
#endif
        sp_visit_entry_atoms(p, key, entry, true);   // the bucket's atoms of this cell only
        return;
    }
#endif
    float r = max(ry, u_min_distance);
    float ir = 1.0 / r, ir2 = ir * ir, ir3 = ir2 * ir;
    vec4 m0 = sp_record_texel(rec, 3.0);
    float f = m0.x * ir;
    vec3 g = -m0.x * ir3 * y;
#if SP_MP_ORDER >= 1
    const float SQ2 = 1.4142135623730951;
    vec3 D = vec3(SQ2 * m0.z, -SQ2 * m0.w, m0.y);
    float dy = dot(D, y);
    float ir5 = ir3 * ir2;
    f += dy * ir3;
    g += D * ir3 - 3.0 * dy * ir5 * y;
#endif
#if SP_MP_ORDER >= 2
    vec4 m1 = sp_record_texel(rec, 4.0);
    vec4 m2 = sp_record_texel(rec, 5.0);
    const float K = 0.6123724356957945, J = 1.2247448713915890;
    mat3 Q = mat3(-0.5 * m1.x + 2.0 * K * m1.w, -2.0 * K * m2.x, J * m1.y,
                  -2.0 * K * m2.x, -0.5 * m1.x - 2.0 * K * m1.w, -J * m1.z,
                  J * m1.y, -J * m1.z, m1.x);
    vec3 qy = Q * y;
    float yqy = dot(y, qy);
    float ir7 = ir5 * ir2;
    f += yqy * ir5;
    g += 2.0 * qy * ir5 - 5.0 * yqy * ir7 * y;
#endif
    sp_add_term(u_scale * f, u_scale * g, t1.xyz);
}

#endif
#endif

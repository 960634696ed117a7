// dispersion.frag - global dispersion (3.3.3, Figures 13 and 37), one event:
// particle i draws a comparison particle j; if sigma_i - sigma_j exceeds
// factor * c W(0, h') (Eq 48; factor 1 is the derived bound, 0.5 the value
// the thesis found to work, Figure 36), i moves to the influence boundary of
// j rather than on top of it (Figure 37), its repulsion velocity reset.
// The offset from j is a random tangent direction tilted into the surface
// (-u_tilt n_j, 0.5 by default), so the new place has F > 0 and the
// constraint pulls it back onto the surface (DEVIATIONS N-DISP-1); u_tilt 0
// is Figure 37 as printed (j's tangent plane at h'); u_exact 1 puts i exactly
// onto j (3.3.3's original placement, the comparison of Figure 37). A particle whose
// density is unknown (hidden in pass 1), or that draws itself, stays.
// Random numbers: a float hash of (index, event, seed), the same on every
// run on one renderer (determinism), no integer operations.
#include "kernels.glsl"
#include "particle_state.glsl"

uniform sampler2D u_position;
uniform sampler2D u_normal;
uniform sampler2D u_repulsion;
uniform float u_radius;      // h'
uniform float u_strength;    // c
uniform float u_factor;      // of c W(0, h')
uniform float u_event;       // event counter
uniform float u_seed;
uniform float u_tilt;        // of -n_j in the offset direction (N-DISP-1)
uniform float u_exact;       // 1: onto j itself (the original placement Figure 37 improves on)

layout(location = 0) out vec4 o_position;
layout(location = 1) out vec4 o_repulsion;

float sp_rand(float a, float b)
{
    return fract(sin(dot(vec3(a, b, u_seed), vec3(12.9898, 78.233, 37.719))) * 43758.5453);
}

void main()
{
    float index = sp_fragment_index(gl_FragCoord.xy);
    if (index >= u_count) { o_position = vec4(0.0); o_repulsion = vec4(0.0); return; }
    vec2 uv = sp_fragment_uv(gl_FragCoord.xy);
    vec4 p = texture(u_position, uv);
    vec4 rep = texture(u_repulsion, uv);
    o_position = p;
    o_repulsion = rep;
    float j = min(floor(sp_rand(index, u_event) * u_count), u_count - 1.0);
    if (j == index || rep.w < 0.0 || sp_is_lost(p.w)) return;
    vec2 juv = sp_particle_uv(j);
    vec4 pj = texture(u_position, juv);
    float sj = texture(u_repulsion, juv).w;
    vec3 nj = texture(u_normal, juv).xyz;
    if (sj < 0.0 || sp_is_lost(pj.w)) return;
    if (rep.w - sj <= u_factor * u_strength * sp_spiky(vec3(0.0), u_radius)) return;   // Eq 48
    // a random direction in the tangent plane of j, tilted into the surface
    float phi = 6.28318530718 * sp_rand(index + 0.5, u_event + 0.25);
    vec3 a = abs(nj.x) < 0.9 ? vec3(1.0, 0.0, 0.0) : vec3(0.0, 1.0, 0.0);
    vec3 t1 = dot(nj, nj) > 0.0 ? normalize(cross(nj, a)) : vec3(1.0, 0.0, 0.0);
    vec3 t2 = cross(nj, t1);
    vec3 dir = normalize(cos(phi) * t1 + sin(phi) * t2 - u_tilt * nj);
    // u_exact 1: exactly onto j (the offset scaled by 0, float only: no branch on an int)
    o_position = vec4(pj.xyz + (1.0 - u_exact) * u_radius * dir, 0.0);
    o_repulsion = vec4(0.0, 0.0, 0.0, -1.0);
}

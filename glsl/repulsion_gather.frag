// repulsion_gather.frag - the gather variant of pass 2 (DEVIATIONS
// N-NEIGH-GATHER), a named option beside the scatter pass of 3.6.4
// (`[effects.repulsion] search = "gather"`, SP_SEARCH_GATHER): each particle
// reads the pixels of the pass-1 image that its disc of radius h' covers
// (Figure 19's disc, from the receiving side), sums Eq 46's force and Eq 45's
// density over the particles stored there itself and integrates Eq 47 in
// the same pass: no blended pass-2 target, no read-back through the
// projection. The pairs are those of the scatter pass with the roles of
// the pixel swapped: the scatter pass finds j for every base particle i
// when j is front-most in its pixel (a hidden receiver gets nothing); the
// gather pass gives every particle a force, from the neighbours that are
// front-most in their pixels. On a plane without pixel collisions both are
// the brute-force sums (tests/study/test_gather.py).
//
// Inside the Shader Model 3.0 profile (docs/SM3_PROFILE.md): float loop
// counters bounded by a uniform (ps_3_0's `loop aL, i#`, at most 255
// iterations each: sp_neighbours_step refuses a wider window), reads at
// texel centres with textureLod (tex2Dlod), no integer arithmetic.
#include "kernels.glsl"
#include "particle_state.glsl"
#include "projection.glsl"
#include "repulsion_eq47.glsl"

uniform sampler2D u_position;
uniform sampler2D u_normal;
uniform sampler2D u_repulsion;   // previous P_rep (xyz), density (w)
uniform sampler2D u_image;       // pass 1: position, index (index < 0: empty)
#ifndef SP_LAYERS
#define SP_LAYERS 1
#endif
#if SP_LAYERS > 1                // the deeper layers of a depth-peeled image (N-NEIGH-PEEL)
uniform sampler2D u_image1;
#endif
#if SP_LAYERS > 2
uniform sampler2D u_image2;
#endif
#if SP_LAYERS > 3
uniform sampler2D u_image3;
#endif
uniform float u_radius;          // h'
uniform float u_strength;        // c of Eq 45-46
uniform float u_pixels_per_unit; // of the position image
uniform float u_window;          // most pixels in a row or column of the disc: the loops' bound

out vec4 o_repulsion;

// The kernels' constants with c of Eq 45-46, computed once a fragment.
float g_c15;   // c 15 / (pi h'^6) of W_spiky
float g_c45;   // -c 45 / (pi h'^6) of grad W_spiky

// Eq 45-46: the terms of the particle q stored at a pixel on particle i at
// p (none where the pixel is empty, holds i itself, or q lies beyond h'):
// sp_spiky and sp_spiky_grad (kernels.glsl) written out without branches,
// with one inverse square root for r and 1 / r. A software rasteriser runs
// both sides of a branch across its SIMD lanes anyway; this form cut the
// pass by 12-15 % on llvmpipe (docs/COMPUTE.md, the gather's arithmetic).
void sp_gather_term(vec4 q, vec3 p, float index, inout vec3 f, inout float rho)
{
    vec3 d = p - q.xyz;                                  // p_i - p_j
    float r2 = dot(d, d);
    float on = (q.w < 0.0 || q.w == index || r2 >= u_radius * u_radius) ? 0.0 : 1.0;
    float inv_r = inversesqrt(max(r2, 1e-30));
    float t = max(u_radius - r2 * inv_r, 0.0);           // h' - r
    float tt = on * t * t;
    f -= ((r2 > 0.0 ? g_c45 * inv_r : 0.0) * tt) * d;    // Eq 46 on i (none at r = 0, 2.3.1)
    rho += g_c15 * tt * t;                               // Eq 45
}

void main()
{
    float index = sp_fragment_index(gl_FragCoord.xy);
    if (index >= u_count) { o_repulsion = vec4(0.0); return; }
    vec2 uv = sp_fragment_uv(gl_FragCoord.xy);
    vec4 p = texture(u_position, uv);
    vec3 prev = texture(u_repulsion, uv).xyz;
    vec3 f = vec3(0.0);
    float sigma = -1.0;
    if (!sp_is_lost(p.w)) {
        // A neighbour within h' projects within h' pixels_per_unit of w (the
        // orthographic projection shortens distances); the rasteriser snaps a
        // point by at most 1/512 px per axis (1/256 px subpixel grid), so the
        // pixels meeting the disc of radius R hold every such neighbour.
        vec2 w = sp_ortho_window(p.xyz);
        float R = u_radius * u_pixels_per_unit + 1.0 / 256.0;
        float y0 = max(floor(w.y - R), 0.0);
        float y1 = min(floor(w.y + R), u_image_size.y - 1.0);
        float rho = 0.0;
        g_c15 = u_strength * (15.0 / (SP_PI * sp_pow6(u_radius)));
        g_c45 = u_strength * (-45.0 / (SP_PI * sp_pow6(u_radius)));
        vec2 inv_size = 1.0 / u_image_size;
        for (float k = 0.0; k < u_window; k += 1.0) {
            float y = y0 + k;
            if (y > y1) break;
            // the row's half-width: the disc at the row's nearest point to w
            float dy = max(0.0, max(y - w.y, w.y - (y + 1.0)));
            float half_w = sqrt(max(R * R - dy * dy, 0.0));
            float x0 = max(floor(w.x - half_w), 0.0);
            float x1 = min(floor(w.x + half_w), u_image_size.x - 1.0);
            for (float i = 0.0; i < u_window; i += 1.0) {
                float x = x0 + i;
                if (x > x1) break;
                vec2 tuv = (vec2(x, y) + 0.5) * inv_size;   // the texel's centre
                sp_gather_term(textureLod(u_image, tuv, 0.0), p.xyz, index, f, rho);
#if SP_LAYERS > 1
                sp_gather_term(textureLod(u_image1, tuv, 0.0), p.xyz, index, f, rho);
#endif
#if SP_LAYERS > 2
                sp_gather_term(textureLod(u_image2, tuv, 0.0), p.xyz, index, f, rho);
#endif
#if SP_LAYERS > 3
                sp_gather_term(textureLod(u_image3, tuv, 0.0), p.xyz, index, f, rho);
#endif
            }
        }
        sigma = rho + u_strength * sp_spiky(vec3(0.0), u_radius);   // with the own term (Eq 48)
    }
    o_repulsion = vec4(sp_repulsion_eq47(prev, f, texture(u_normal, uv).xyz), sigma);
}

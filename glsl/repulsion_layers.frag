// repulsion_layers.frag - pass 2 over a depth-peeled position image (issue
// 16, DEVIATIONS N-NEIGH-PEEL): repulsion.frag's splat for SP_LAYERS = K
// layers at once, one blended RGBA16F target per layer (at most 4: the
// Shader Model 3.0 render targets), so that each of the K particles stored
// at a pixel receives the base particle's Eq 45-46 terms.
#include "kernels.glsl"
#include "projection.glsl"

#ifndef SP_LAYERS
#define SP_LAYERS 2
#endif
uniform sampler2D u_image;       // layer 0 (pass 1): position, index (index < 0: empty)
const float SP_DISC_MARGIN = 0.72;   // as repulsion.frag
uniform sampler2D u_image1;
#if SP_LAYERS > 2
uniform sampler2D u_image2;
#endif
#if SP_LAYERS > 3
uniform sampler2D u_image3;
#endif
uniform float u_radius;          // h'
uniform float u_strength;        // c of Eq 45-46

in vec4 v_base;
in vec2 v_disc;
layout(location = 0) out vec4 o_accum0;
layout(location = 1) out vec4 o_accum1;
#if SP_LAYERS > 2
layout(location = 2) out vec4 o_accum2;
#endif
#if SP_LAYERS > 3
layout(location = 3) out vec4 o_accum3;
#endif

// the base particle's terms for the particle q stored at this pixel (zero
// where there is none, it is the base particle itself or lies beyond h')
vec4 sp_term(vec4 q)
{
    vec3 d = q.xyz - v_base.xyz;                 // p_j - p_i
    if (q.w < 0.0 || q.w == v_base.w || dot(d, d) >= u_radius * u_radius) return vec4(0.0);
    return vec4(-u_strength * sp_spiky_grad(d, u_radius), u_strength * sp_spiky(d, u_radius));
}

void main()
{
    vec2 off = (gl_PointCoord - 0.5) * v_disc.x;
    if (dot(off, off) > (v_disc.y + SP_DISC_MARGIN) * (v_disc.y + SP_DISC_MARGIN)) discard;
    vec2 uv = gl_FragCoord.xy / u_image_size;
    o_accum0 = sp_term(texture(u_image, uv));
    o_accum1 = sp_term(texture(u_image1, uv));
#if SP_LAYERS > 2
    o_accum2 = sp_term(texture(u_image2, uv));
#endif
#if SP_LAYERS > 3
    o_accum3 = sp_term(texture(u_image3, uv));
#endif
}

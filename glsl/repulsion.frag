// repulsion.frag - pass 2: at each pixel x of the base particle's disc, read
// the particle stored at x by pass 1; if it is another particle within h'
// in world space, add the base particle's contribution to it:
//   xyz: the repulsion force of Eq 46, -c grad W(p_j - p_i, h')
//   w:   the density of Eq 45,          c W(p_j - p_i, h')
// Additive blending sums the contributions of all base particles at x
// (Figure 20). The kernel is W_spiky: finite at 0 (Eq 48 needs W(0, h'))
// and with a gradient that does not vanish near 0 (DEVIATIONS N-REF-2).
#include "kernels.glsl"
#include "projection.glsl"

uniform sampler2D u_image;       // pass 1: position, index (index < 0: empty)
const float SP_DISC_MARGIN = 0.72;   // sqrt(2) / 2 + 2 sqrt(2) / 512, rounded up
uniform float u_radius;          // h'
uniform float u_strength;        // c of Eq 45-46

in vec4 v_base;
in vec2 v_disc;
out vec4 o_accum;

void main()
{
    // Outside the projected disc of radius h' plus half a pixel diagonal
    // (a stored particle lies anywhere in its pixel) and the rasteriser's
    // snap of both points, no particle can lie within h': skip the fetch
    // (the margin was a whole pixel, 12 % more fetches at 4.5 px).
    vec2 off = (gl_PointCoord - 0.5) * v_disc.x;
    if (dot(off, off) > (v_disc.y + SP_DISC_MARGIN) * (v_disc.y + SP_DISC_MARGIN)) discard;
    vec4 q = texture(u_image, gl_FragCoord.xy / u_image_size);
    if (q.w < 0.0 || q.w == v_base.w) discard;   // empty, or the base particle itself
    vec3 d = q.xyz - v_base.xyz;                 // p_j - p_i
    if (dot(d, d) >= u_radius * u_radius) discard;
    o_accum = vec4(-u_strength * sp_spiky_grad(d, u_radius), u_strength * sp_spiky(d, u_radius));
}

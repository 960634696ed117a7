// repulsion_integrate.frag - each particle reads its own force and density
// back through the stored projection (3.6.4, last paragraphs) and
// integrates the repulsion velocity (Eq 47, repulsion_eq47.glsl), with the
// component along the surface normal removed (SP_TANGENTIAL 1, DEVIATIONS
// N-REF-6: Eq 36 removes it from the velocity each step, not from the
// stored P, where it would keep accumulating).
// A particle hidden behind another in pass 1 (the pixel holds another
// index) reads nothing: its force is 0 this step and its density is marked
// unknown (w = -1), so dispersion skips it (DEVIATIONS N-NEIGH-1).
// |P_rep| is clamped to the repulsion limit u_max_speed (default h'/4 per
// step), so repulsion cannot carry a particle off the surface faster than
// the constraint's bounded correction brings it back (DEVIATIONS N-NEIGH-3;
// SP_SPEED_LIMIT 0: unclamped, Eq 47 as printed). SP_OWN_PIXEL 0 reads the
// sums of the projected pixel whoever is stored there (3.6.4 as printed).
// The density includes the particle's own term c W(0, h') (Eq 48 needs it).
#include "kernels.glsl"
#include "particle_state.glsl"
#include "projection.glsl"
#include "repulsion_eq47.glsl"

uniform sampler2D u_position;
uniform sampler2D u_normal;
uniform sampler2D u_repulsion;   // previous P_rep (xyz), density (w)
uniform sampler2D u_image;       // pass 1
uniform sampler2D u_accum;       // pass 2
uniform float u_radius;
uniform float u_strength;
#ifndef SP_OWN_PIXEL
#define SP_OWN_PIXEL 1
#endif

#ifndef SP_LAYERS
#define SP_LAYERS 1
#endif
#if SP_LAYERS > 1
// A depth-peeled image (DEVIATIONS N-NEIGH-PEEL): a particle
// hidden in layer 0 is stored in at most one deeper layer; its sums are
// that layer's.
uniform sampler2D u_image1;
uniform sampler2D u_accum1;
#if SP_LAYERS > 2
uniform sampler2D u_image2;
uniform sampler2D u_accum2;
#endif
#if SP_LAYERS > 3
uniform sampler2D u_image3;
uniform sampler2D u_accum3;
#endif
bool sp_deeper_sums(vec3 p, float index, out vec4 acc)
{
    acc = vec4(0.0);
    vec2 iuv = sp_find_own_pixel(u_image1, p, index);
    if (iuv.x >= 0.0) { acc = texture(u_accum1, iuv); return true; }
#if SP_LAYERS > 2
    iuv = sp_find_own_pixel(u_image2, p, index);
    if (iuv.x >= 0.0) { acc = texture(u_accum2, iuv); return true; }
#endif
#if SP_LAYERS > 3
    iuv = sp_find_own_pixel(u_image3, p, index);
    if (iuv.x >= 0.0) { acc = texture(u_accum3, iuv); return true; }
#endif
    return false;
}
#endif

out vec4 o_repulsion;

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
#if SP_OWN_PIXEL
        vec2 iuv = sp_find_own_pixel(u_image, p.xyz, index);
#else
        // 3.6.4 as printed: the sums of the pixel the particle projects to,
        // the front particle's where another hides it (SP_OWN_PIXEL 0)
        vec2 iuv = (floor(sp_ortho_window(p.xyz)) + 0.5) / u_image_size;
        if (any(lessThan(iuv, vec2(0.0))) || any(greaterThan(iuv, vec2(1.0)))) iuv = vec2(-1.0);
#endif
        if (iuv.x >= 0.0) {
            vec4 acc = texture(u_accum, iuv);
            f = acc.xyz;
            sigma = acc.w + u_strength * sp_spiky(vec3(0.0), u_radius);
        }
#if SP_LAYERS > 1
        vec4 deep;
        if (iuv.x < 0.0 && sp_deeper_sums(p.xyz, index, deep)) {
            f = deep.xyz;
            sigma = deep.w + u_strength * sp_spiky(vec3(0.0), u_radius);
        }
#endif
    }
    o_repulsion = vec4(sp_repulsion_eq47(prev, f, texture(u_normal, uv).xyz), sigma);
}

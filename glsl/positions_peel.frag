// positions_peel.frag - pass 1 of a depth-peeled position image (
// DEVIATIONS N-NEIGH-PEEL; [effects.repulsion] layers = K): layer k keeps,
// by the depth test, the front-most of the particles that the earlier
// layers (SP_PEEL = k of them, u_layer0..) did not store at this pixel, so
// the K layers hold the K front-most particles of every pixel (the
// particles 3.6.4's single image hides, 4.2). Peeling by index rather than
// by a depth bound: each layer is a set of distinct particles whatever the
// depth buffer's precision or ties.
// positions_peel.vert clips the particles an earlier layer holds before
// their point set-up; this test stays as the definition.
#include "projection.glsl"

#ifndef SP_PEEL
#define SP_PEEL 1
#endif
uniform sampler2D u_layer0;
#if SP_PEEL > 1
uniform sampler2D u_layer1;
#endif
#if SP_PEEL > 2
uniform sampler2D u_layer2;
#endif

in vec4 v_particle;
out vec4 o_particle;

void main()
{
    vec2 uv = gl_FragCoord.xy / u_image_size;
    if (texture(u_layer0, uv).w == v_particle.w) discard;
#if SP_PEEL > 1
    if (texture(u_layer1, uv).w == v_particle.w) discard;
#endif
#if SP_PEEL > 2
    if (texture(u_layer2, uv).w == v_particle.w) discard;
#endif
    o_particle = v_particle;
}

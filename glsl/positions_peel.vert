// positions_peel.vert - pass 1 of a deeper layer of a depth-peeled position
// image (DEVIATIONS N-NEIGH-PEEL): positions.vert, except that a
// particle an earlier layer stored already (SP_PEEL = k layers, found in
// the 2 x 2 pixels nearest its projection as the read-back finds it) is
// clipped in the vertex stage, so llvmpipe's point set-up (about 20 times
// the vertex stage's cost, bench constraint) is paid only for the
// particles still to be placed. positions_peel.frag keeps the index test.
#include "particle_state.glsl"
#include "projection.glsl"

#ifndef SP_PEEL
#define SP_PEEL 1
#endif
uniform sampler2D u_position;
uniform sampler2D u_layer0;
#if SP_PEEL > 1
uniform sampler2D u_layer1;
#endif
#if SP_PEEL > 2
uniform sampler2D u_layer2;
#endif
in float a_index;      // the particle's number (csrc/draw.c: no gl_VertexID in SM 3.0)
out vec4 v_particle;   // world position, particle index

bool sp_stored_before(vec3 p, float index)
{
    if (sp_find_own_pixel(u_layer0, p, index).x >= 0.0) return true;
#if SP_PEEL > 1
    if (sp_find_own_pixel(u_layer1, p, index).x >= 0.0) return true;
#endif
#if SP_PEEL > 2
    if (sp_find_own_pixel(u_layer2, p, index).x >= 0.0) return true;
#endif
    return false;
}

void main()
{
    float index = a_index;
    vec4 p = texture(u_position, sp_particle_uv(index));
    v_particle = vec4(p.xyz, index);
    gl_PointSize = 1.0;
    bool skip = sp_is_lost(p.w) || sp_stored_before(p.xyz, index);
    gl_Position = skip ? vec4(2.0, 2.0, 2.0, 1.0) : sp_ortho_clip(p.xyz);
}

// positions.vert - pass 1 of the image-space search (3.6.4, Figure 21 step
// 1): every particle as one point at its orthographic projection. Lost
// particles (status 1: no surface there) take no part.
#include "particle_state.glsl"
#include "projection.glsl"

uniform sampler2D u_position;
in float a_index;      // the particle's number (csrc/draw.c: no gl_VertexID in SM 3.0)
out vec4 v_particle;   // world position, particle index

void main()
{
    float index = a_index;
    vec4 p = texture(u_position, sp_particle_uv(index));
    v_particle = vec4(p.xyz, index);
    gl_PointSize = 1.0;
    gl_Position = sp_is_lost(p.w) ? vec4(2.0, 2.0, 2.0, 1.0) : sp_ortho_clip(p.xyz);
}

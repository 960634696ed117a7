// occupancy.vert - the occupancy pass of the probes (csrc/adapt.c):
// every particle as one point at the texel of its occupancy bucket, the
// float Eq 52-53 of hash.glsl over cells of side u_occ_cell; with additive
// blending the texel counts the particles in its bucket. Lost particles
// (status 1) count for none.
#include "particle_state.glsl"
#include "hash.glsl"

uniform sampler2D u_position;
uniform vec2 u_occ_size;     // the occupancy texture's W, H
uniform float u_occ_hash;    // its buckets
uniform float u_occ_cell;    // the cell side
in float a_index;

void main()
{
    vec4 p = texture(u_position, sp_particle_uv(a_index));
    float bucket = sp_hash_cell(sp_cell(p.xyz, u_occ_cell, 0.0), u_occ_hash);
    vec2 uv = sp_texel_uv(bucket, u_occ_size.x, 1.0 / u_occ_size);
    gl_PointSize = 1.0;
    gl_Position = sp_is_lost(p.w) ? vec4(2.0, 2.0, 2.0, 1.0) : vec4(uv * 2.0 - 1.0, 0.0, 1.0);
}

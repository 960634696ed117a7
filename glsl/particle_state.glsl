// particle_state.glsl - how a fragment of a fullscreen pass over the
// particle textures finds its particle, and how a vertex finds its texel.
// The position texture's w holds status + 4 * stuck: the status of the last
// constraint step (0 ok, 1 lost, 2 degenerate, 3 clipped) and the number of
// consecutive steps the particle has stayed off the surface (see
// constraint.frag: particles trapped in a pocket of F > T).
// Particle i lives at texel (i mod W, floor(i / W)) of every state texture;
// texels at i >= count are unused and written as zeros.
#include "addressing.glsl"
uniform vec2 u_state_size;   // W, H of the particle textures
uniform float u_count;       // particles in use

// frag: gl_FragCoord.xy of a fullscreen pass over the particle textures
// (an argument, so that vertex shaders may include this file too).
float sp_status(float w) { return mod(w, 4.0); }
float sp_stuck(float w) { return floor(w / 4.0); }
bool sp_is_lost(float w) { return sp_status(w) == 1.0; }

float sp_fragment_index(vec2 frag)
{
    vec2 px = floor(frag);
    return px.y * u_state_size.x + px.x;
}

vec2 sp_fragment_uv(vec2 frag) { return frag / u_state_size; }

// The texel centre of particle `index` (float arithmetic, SM 3.0 style),
// exact for every index below 2^24 (addressing.glsl; the former
// floor((index + 0.5) / W) gave column -1 at index 8392703 for W = 4096,
// HARD_CASES BUG-ADDRESS-2^23).
vec2 sp_particle_uv(float index)
{
    return sp_texel_uv(index, u_state_size.x, 1.0 / u_state_size);
}

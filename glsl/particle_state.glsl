// particle_state.glsl - how a fragment of a fullscreen pass over the
// particle textures finds its particle, and how a vertex finds its texel.
// Particle i lives at texel (i mod W, floor(i / W)) of every state texture;
// texels at i >= count are unused and written as zeros.
uniform vec2 u_state_size;   // W, H of the particle textures
uniform float u_count;       // particles in use

// frag: gl_FragCoord.xy of a fullscreen pass over the particle textures
// (an argument, so that vertex shaders may include this file too).
float sp_fragment_index(vec2 frag)
{
    vec2 px = floor(frag);
    return px.y * u_state_size.x + px.x;
}

vec2 sp_fragment_uv(vec2 frag) { return frag / u_state_size; }

// The texel centre of particle `index` (float arithmetic, SM 3.0 style).
vec2 sp_particle_uv(float index)
{
    float row = floor((index + 0.5) / u_state_size.x);
    float col = index - row * u_state_size.x;
    return (vec2(col, row) + 0.5) / u_state_size;
}

// test_addressing.frag - particle_state.glsl's addressing on chosen particle
// indices, for tests/study/test_surface.py: the sparse check of indices up to
// 2^24 - 1 without a particle state of that size. Input texel k (read at
// its centre, nearest filtering): (index i, pixel x, pixel y, 0). Output:
//   xy: sp_particle_uv(i), the texel centre every pass reads particle i at
//   z:  sp_fragment_index of a fragment at pixel (x, y) of the state
//   w:  the column of the former floor((i + 0.5) / W) addressing, to show
//       where it fails (-1 at i = 8392703 for W = 4096)
#include "particle_state.glsl"

uniform sampler2D points;
uniform vec2 points_size;
out vec4 result;

void main()
{
    vec4 q = texture(points, gl_FragCoord.xy / points_size);
    float row = floor((q.x + 0.5) / u_state_size.x);
    float col = q.x - row * u_state_size.x;
    result = vec4(sp_particle_uv(q.x), sp_fragment_index(q.yz + 0.5), col);
}

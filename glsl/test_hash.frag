// test_hash.frag - glsl/hash.glsl on one input per texel, for
// tests/study/test_hash_gpu.py (GPU against csrc/hash.c, bit for bit).
//
// mode 0 (points): the texel's xyz is a point x; writes
//     (sp_hash(x, cell_size, offset, hash_size), sp_cell(x, cell_size, offset))
// mode 1 (cells): the texel's xyz is a cell B (integer-valued floats); writes
//     (sp_hash_cell(B, hash_size), sp_cell_key(B), 0, 0)
// mode 2 (Eq 52's arithmetic, to measure it): the texel's xyz is a point x;
//     writes (t.x, q.x, q.y, q.z) with t = x + offset, q = t / cell_size, the
//     same expressions as sp_cell before its floor
//
// The texel is read with texelFetch at ivec2(gl_FragCoord.xy): the same
// texel as texture(points, gl_FragCoord.xy / size) with nearest filtering,
// without depending on the sampler's filter state.
#include "hash.glsl"

uniform sampler2D points;
uniform int mode;
uniform float cell_size;
uniform float offset;
uniform float hash_size;
out vec4 result;

void main()
{
    vec3 p = texelFetch(points, ivec2(gl_FragCoord.xy), 0).xyz;
    if (mode == 0) {
        vec3 b = sp_cell(p, cell_size, offset);
        result = vec4(sp_hash(p, cell_size, offset, hash_size), b);
    } else if (mode == 1) {
        result = vec4(sp_hash_cell(p, hash_size), sp_cell_key(p), 0.0, 0.0);
    } else {
        vec3 t = p + vec3(offset);
        vec3 q = t / cell_size;
        result = vec4(t.x, q);
    }
}

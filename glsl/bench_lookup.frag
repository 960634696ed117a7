// bench_lookup.frag - texture-lookup microbenchmark (harness/surfpart_study/bench/lookups.py).
// A fullscreen pass over a W x H target; every fragment makes SP_LOOKUPS
// lookups into one pool texture and sums what it read into its output, so
// that no lookup can be dropped. Compile-time variants (defines):
//
//   SP_LOOKUPS     N, lookups per fragment (0: the no-lookup baseline of
//                  the same pass; the loop bound is a constant)
//   SP_DEPENDENT   1: a pointer chase - each address is decoded from the
//                  texel the previous lookup returned (the hash cell table
//                  -> pool pattern of atom_lookup.glsl, carried on); 0: every
//                  address is computed from the fragment index and the
//                  loop counter only
//   SP_FETCH       1: texelFetch with ivec2 addressing (shift and mask of a
//                  power-of-two width); 0: texture() at the normalised texel
//                  centre from sp_texel_uv (addressing.glsl, float
//                  arithmetic, nearest filtering: the Shader Model 3.0 way)
//
// This benchmark shader is outside the Shader Model 3.0 profile
// (docs/SM3_PROFILE.md) whatever SP_FETCH says: its address generator works
// in uint arithmetic; only the lookup itself is what SP_FETCH selects.
//
// Addresses. Lookup j of fragment i visits sequence element
//     k = (u_base + i + j * F) mod count          (F fragments, count texels)
// at texel A(k), where A is a bijection of [0, count) (count a power of 2):
//     x = (k * m1) & mask;  x ^= x >> s;  x = (x * m2) & mask
// m1 = m2 = 1 and s = 31 make A the identity ("hash order": neighbouring
// fragments read neighbouring texels); seeded odd m1, m2 and s = n/2 make
// it a seeded pseudo-random permutation ("shuffled"). Both orders run the
// same instructions. The pointer-chase texture holds at texel A(k) the
// encoded A(k + F), so the dependent and independent variants visit the
// same texels in the same order: only the dependency differs.
//
// Encoding. Texel = (lo, mid, hi, payload) with index = lo + 2048 mid +
// 2048^2 hi and lo, mid < 2048: exact in RGBA16F too (half floats hold
// every integer up to 2048), and the same decode runs for both formats.
// u_base rotates from pass to pass (by N * F) so that over the timed
// repetitions the whole pool is streamed through the caches: a pool larger
// than a cache level cannot stay resident in it.
#include "addressing.glsl"

uniform sampler2D u_pool;
uniform vec2 u_pool_size;   // (W, H) of the pool as floats (texture() path)
uniform int u_log2w;        // log2 W (texelFetch path)
uniform int u_mask;         // count - 1
uniform int u_m1;           // permutation multipliers (odd)
uniform int u_m2;
uniform int u_shift;        // permutation xor-shift (31: none)
uniform int u_base;         // sequence offset of this pass
uniform int u_frags;        // F = target W * H
uniform int u_target_w;

out vec4 o_sum;

#ifndef SP_LOOKUPS
#define SP_LOOKUPS 1
#endif
#ifndef SP_DEPENDENT
#define SP_DEPENDENT 0
#endif
#ifndef SP_FETCH
#define SP_FETCH 1
#endif

uint bench_perm(uint k)
{
    uint mask = uint(u_mask);
    uint x = (k * uint(u_m1)) & mask;
    x ^= x >> uint(u_shift);
    return (x * uint(u_m2)) & mask;
}

vec4 bench_read(uint addr)
{
#if SP_FETCH
    uint w1 = (1u << uint(u_log2w)) - 1u;
    return texelFetch(u_pool, ivec2(int(addr & w1), int(addr >> uint(u_log2w))), 0);
#else
    return texture(u_pool, sp_texel_uv(float(addr), u_pool_size.x, 1.0 / u_pool_size));
#endif
}

void main()
{
    ivec2 px = ivec2(gl_FragCoord.xy);
    uint i = uint(px.y * u_target_w + px.x);
    vec4 sum = vec4(float(i) * 1e-7);
#if SP_LOOKUPS > 0
    uint k = uint(u_base) + i;
    uint addr = bench_perm(k & uint(u_mask));
    for (int j = 0; j < SP_LOOKUPS; ++j) {
#if SP_DEPENDENT
        vec4 t = bench_read(addr);
        sum += t;
        addr = uint(t.x + 2048.0 * t.y + 4194304.0 * t.z);
#else
        sum += bench_read(addr);
        k += uint(u_frags);
        addr = bench_perm(k & uint(u_mask));
#endif
    }
#endif
    o_sum = sum;
}

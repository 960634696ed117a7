// hash.glsl - the spatial hash function of the fluid atoms (thesis 3.6.2),
// Eq 52-53 in float arithmetic only (no integer or bit operations: the
// Shader Model 3.0 way), written as the same float operations in the same
// order as csrc/hash.c (sp__cell1, sp__hash_cell):
//     t = x + c;  q = t / s;  B = floor(q)                        Eq 52, per axis
//     a = Bx*p1;  b = By*p2;  d = Bz*p3;  S = a + b;  S = S + d   Eq 53 sum (the cell key)
//     m = S - h*floor(S/h)                                        Eq 53 mod
//     if (m >= h) m -= h;  if (m < 0) m += h;                     rounding fix-ups
//     m = clamp(m, 0, h - 1)                                      beyond the exact range
// p1, p2, p3 = 11113, 12979, 13513. SP_HASH_FUNCTION 1 selects a uint32
// Eq 53 instead (below); the default 0 is this float one.
//
// Contract (measured in tests/study/test_hash.py for the C side): H equals the
// exact integer (Bx p1 + By p2 + Bz p3) mod h whenever
//     |Bx| p1 + |By| p2 + |Bz| p3 + h <= 2^24,
// and lies in [0, h - 1] everywhere. GLSL 3.30 has no `precise`, and its `/`
// may be off by 2.5 ulp: a floor(S/h) off by one is undone by the fix-ups,
// so Eq 53 is still exact in the range if the compiler does not fuse a*b+c
// into an fma that rounds differently (the products and sums are exact
// integers below 2^24 there, so fusing changes nothing inside the range).
// Eq 52 is not immune: a point within a few ulp of a cell face may fall in
// the neighbouring cell on the GPU but not on the CPU.
#ifndef SP_HASH_GLSL
#define SP_HASH_GLSL

const float SP_HASH_P1 = 11113.0;
const float SP_HASH_P2 = 12979.0;
const float SP_HASH_P3 = 13513.0;

// Eq 52: the grid cell B = floor((x + c) / s) of point x.
vec3 sp_cell(vec3 x, float cell, float offset)
{
    vec3 t = x + vec3(offset);
    vec3 q = t / cell;
    return floor(q);
}

// The cell key Bx p1 + By p2 + Bz p3 (Eq 53 before the mod), summed left to
// right; csrc/hash.c stores it in the velocity pool's w (N-HASH-3).
float sp_cell_key(vec3 b)
{
    float a = b.x * SP_HASH_P1;
    float bb = b.y * SP_HASH_P2;
    float d = b.z * SP_HASH_P3;
    float s = a + bb;
    s = s + d;
    return s;
}

#ifndef SP_HASH_FUNCTION
#define SP_HASH_FUNCTION 0
#endif

#if SP_HASH_FUNCTION == 1
// SP_HASH_FUNCTION 1 (sp_hash_function UINT32, DEVIATIONS N-HASH-UINT): a
// modern option beside the float Eq 53, for measuring what the Shader
// Model 3.0 arithmetic costs. Not legacy-faithful, it is
// outside the Shader Model 3.0 profile (integer operations,
// docs/SM3_PROFILE.md); never compiled unless asked for. csrc/hash.c sp__cell_u32 and
// sp__hash_cell_u32 do the same: each cell coordinate clamped to +-2^24,
// converted through int (two's complement, the bit pattern kept by
// uint(int)), then (Bx p1 + By p2 + Bz p3) mod 2^32 (uint wraps) mod h.
uint sp_cell_u32(float b)
{
    return uint(int(clamp(b, -16777216.0, 16777216.0)));
}

float sp_hash_cell(vec3 b, float hash_size)
{
    uint s = sp_cell_u32(b.x) * 11113u + sp_cell_u32(b.y) * 12979u + sp_cell_u32(b.z) * 13513u;
    return float(s % uint(hash_size));
}
#else
// Eq 53: the bucket of cell b in [0, hash_size), as a float integer.
float sp_hash_cell(vec3 b, float hash_size)
{
    float s = sp_cell_key(b);
    float q = s / hash_size;
    float fq = floor(q);
    float hq = hash_size * fq;
    float m = s - hq;
    if (m >= hash_size) m = m - hash_size;
    if (m < 0.0) m = m + hash_size;
    m = clamp(m, 0.0, hash_size - 1.0);
    return m;
}
#endif

// Eq 52 + 53: the bucket of point x.
float sp_hash(vec3 x, float cell, float offset, float hash_size)
{
    return sp_hash_cell(sp_cell(x, cell, offset), hash_size);
}

#endif

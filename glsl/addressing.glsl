// addressing.glsl - 1D indices into 2D RGBA32F textures, in float arithmetic
// only (3.6.3: the hash cell table and the attribute pools are textures of
// width W, element i at column i mod W, row floor(i / W)). For texture()
// with nearest filtering: the result is the normalised centre of the texel.
//     row = floor(i / W);  col = i - row * W
//     if (col < 0) { row -= 1; col += W; }      fix-ups: GLSL's `/` may be off
//     if (col >= W) { row += 1; col -= W; }      by 2.5 ulp and floor by one
//     uv = (col + 0.5, row + 0.5) * inv_size
// Exact for every integer index below 2^24: row * W and col are exact float
// integers there, so the fix-ups see the true remainder. (The shorter
// floor((i + 0.5) / W) fails from 2^23 on, where i + 0.5 rounds.)
#ifndef SP_ADDRESSING_GLSL
#define SP_ADDRESSING_GLSL

// The integer texel coordinate (col, row), as floats, of element `index` in
// a texture `width` texels wide.
vec2 sp_texel_coord(float index, float width)
{
    float row = floor(index / width);
    float col = index - row * width;
    if (col < 0.0) { row = row - 1.0; col = col + width; }
    if (col >= width) { row = row + 1.0; col = col - width; }
    return vec2(col, row);
}

// index: element number (a float integer); width: texture width in texels;
// inv_size: (1 / width, 1 / height). The normalised centre of its texel.
vec2 sp_texel_uv(float index, float width, vec2 inv_size)
{
    return (sp_texel_coord(index, width) + vec2(0.5)) * inv_size;
}

#endif

// addressing.glsl - 1D indices into 2D RGBA32F textures, in float arithmetic
// only (3.6.3: the hash cell table and the attribute pools are textures of
// width W, element i at column i mod W, row floor(i / W)). For texture()
// with nearest filtering: the result is the normalised centre of the texel.
//     row = floor((i + 0.5) / W)      (the + 0.5 keeps a division that is off
//     col = i - row * W                by a few ulp from flooring wrongly:
//     uv  = (col + 0.5, row + 0.5) * inv_size   (i + 0.5) / W is never within
//                                      0.5 / W of an integer)
// Exact for integer indices below 2^24 (every float integer there is exact).
#ifndef SP_ADDRESSING_GLSL
#define SP_ADDRESSING_GLSL

// index: element number (a float integer); width: texture width in texels;
// inv_size: (1 / width, 1 / height).
vec2 sp_texel_uv(float index, float width, vec2 inv_size)
{
    float row = floor((index + 0.5) / width);
    float col = index - row * width;
    return (vec2(col, row) + vec2(0.5)) * inv_size;
}

// The same, as the integer texel coordinate (col, row) in floats.
vec2 sp_texel_coord(float index, float width)
{
    float row = floor((index + 0.5) / width);
    float col = index - row * width;
    return vec2(col, row);
}

#endif

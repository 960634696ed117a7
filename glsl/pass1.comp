// pass1.comp - pass 1 of the image-space search (3.6.4, Figure 21 step 1)
// by compute, outside the Shader Model 3.0 profile (integer atomics on
// storage buffers; docs/SM3_PROFILE.md, DEVIATIONS N-COMPUTE-PASS1): the same
// pixel-to-particle map as the point pass (glsl/positions.*), without
// GL_POINTS (after Schuetz, Kerbl and Wimmer 2021's closest-point compute
// rasterisation).
//   SP_STAGE 0: each particle projects as positions.vert does and keeps the
//               front-most depth per pixel by atomicMin on its 24-bit depth
//               (the depth buffer's unorm24, GL_LESS);
//   SP_STAGE 1: a particle at its pixel's minimum depth offers its index by
//               atomicMin: at equal depth the lowest index wins, as the point
//               pass drawn in index order under GL_LESS keeps the first;
//   SP_STAGE 2: the particle that won its pixel writes its position and
//               index into the RGBA32F image (cleared to w = -1 before
//               stage 0) and sets both keys of the pixel back to empty for
//               the next step: work per particle, none per empty pixel.
layout(local_size_x = SP_LOCAL_X, local_size_y = SP_LOCAL_Y) in;

uniform sampler2D u_position;
uniform ivec2 u_state_size;    // W, H of the particle textures
uniform int u_count;           // particles in use
uniform mat4 u_ortho;          // world -> clip (csrc/neighbours.c)
uniform ivec2 u_image_size;    // resolution of the position image

layout(std430, binding = 0) buffer Depth { uint depth_key[]; };
layout(std430, binding = 1) buffer Index { uint index_key[]; };
layout(rgba32f, binding = 0) uniform writeonly image2D u_image;

const uint EMPTY = 0xffffffffu;

void main()
{
    int i = int(gl_GlobalInvocationID.x);
    if (i >= u_count) return;
    vec4 p = texelFetch(u_position, ivec2(i % u_state_size.x, i / u_state_size.x), 0);
    if (mod(p.w, 4.0) == 1.0) return;                  // lost: no part in pass 1
    vec4 c = u_ortho * vec4(p.xyz, 1.0);
    if (any(greaterThan(abs(c.xyz), vec3(c.w)))) return;  // the point pass clips it
    // the viewport transform, then the rasteriser's snap to 1/256 px; a
    // point whose snapped centre lies on a pixel edge lands in the pixel
    // below it (measured on llvmpipe against positions.*)
    vec2 half_size = 0.5 * vec2(u_image_size);
    vec2 w = round((c.xy / c.w * half_size + half_size) * 256.0) / 256.0;
    ivec2 px = ivec2(ceil(w)) - 1;
    if (any(lessThan(px, ivec2(0))) || any(greaterThanEqual(px, u_image_size))) return;
    uint key = uint(round(clamp(c.z / c.w * 0.5 + 0.5, 0.0, 1.0) * 16777215.0));
    uint at = uint(px.y * u_image_size.x + px.x);
#if SP_STAGE == 0
    if (key < depth_key[at]) atomicMin(depth_key[at], key);   // an atomic only where it may win
#elif SP_STAGE == 1
    if (depth_key[at] == key) atomicMin(index_key[at], uint(i));
#else
    if (index_key[at] == uint(i)) {
        imageStore(u_image, px, vec4(p.xyz, float(i)));
        depth_key[at] = EMPTY;
        index_key[at] = EMPTY;
    }
#endif
}

// pass1.comp - pass 1 of the image-space search (3.6.4, Figure 21 step 1)
// by compute, outside the Shader Model 3.0 profile (integer atomics on
// storage buffers; docs/SM3_PROFILE.md, DEVIATIONS N-COMPUTE-PASS1): the same
// pixel-to-particle map as the point pass (glsl/positions.*), without
// GL_POINTS (after Schuetz, Kerbl and Wimmer 2021's closest-point compute
// rasterisation). Both keys are cleared to empty and the image to w = -1
// before stage 0 (csrc/compute_pass1.c).
//   SP_STAGE 0: each particle projects as positions.vert does and keeps the
//               front-most depth per pixel by atomicMin on its 24-bit depth
//               (the depth buffer's unorm24, GL_LESS);
//   SP_STAGE 1: a particle at its pixel's minimum depth offers its index by
//               atomicMin: at equal depth the lowest index wins, as the point
//               pass drawn in index order under GL_LESS keeps the first. The
//               first to offer (the key was empty) writes its position and
//               index into the RGBA32F image at once; a later one at the
//               same depth (a tie: rare) appends the pixel to the tie list
//               and counts the tie dispatch's work groups;
//   SP_STAGE 2: one invocation per tie (an indirect dispatch of the groups
//               stage 1 counted): the pixel gets the particle whose index
//               won it. Stage 1 writes and stage 2 mends the rare ties, in
//               place of a third pass over every particle (measured: pass 1
//               2 ms shorter at 65536, docs/COMPUTE.md).
layout(local_size_x = SP_LOCAL_X, local_size_y = SP_LOCAL_Y) in;

uniform sampler2D u_position;
uniform ivec2 u_state_size;    // W, H of the particle textures
uniform int u_count;           // particles in use
uniform mat4 u_ortho;          // world -> clip (csrc/neighbours.c)
uniform ivec2 u_image_size;    // resolution of the position image

layout(std430, binding = 0) buffer Depth { uint depth_key[]; };
layout(std430, binding = 1) buffer Index { uint index_key[]; };
layout(std430, binding = 2) buffer Ties { uint ties[]; };      // pixels where stage 1 met a tie
layout(std430, binding = 3) buffer TieArgs { uint tie_args[4]; }; // the tie dispatch's x, y, z; the ties
layout(rgba32f, binding = 0) uniform writeonly image2D u_image;

const uint EMPTY = 0xffffffffu;

#if SP_STAGE == 2
void main()
{
    uint k = gl_GlobalInvocationID.x;
    if (k >= tie_args[3]) return;
    uint at = ties[k];
    int j = int(index_key[at]);
    vec4 p = texelFetch(u_position, ivec2(j % u_state_size.x, j / u_state_size.x), 0);
    imageStore(u_image, ivec2(int(at) % u_image_size.x, int(at) / u_image_size.x), vec4(p.xyz, float(j)));
}
#else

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
#else
    if (depth_key[at] != key) return;
    if (atomicMin(index_key[at], uint(i)) == EMPTY) {
        imageStore(u_image, px, vec4(p.xyz, float(i)));
    } else {
        // a pixel with k particles at one depth is listed k - 1 times:
        // stage 2 writes the same winner each time
        uint slot = atomicAdd(tie_args[3], 1u);
        ties[slot] = at;
        if (slot % uint(SP_LOCAL_X) == 0u) atomicAdd(tie_args[0], 1u);
    }
#endif
}
#endif

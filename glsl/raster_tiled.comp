// raster_tiled.comp - the display render of csrc/render.c (glsl/sprite.*)
// by a tiled gather rasteriser in compute, outside the Shader Model 3.0 profile
// (integer atomics on storage buffers, buffer textures, image stores;
// docs/SM3_PROFILE.md, DEVIATIONS N-COMPUTE-RENDER; docs/COMPUTE.md).
// The screen is cut into SP_TILE_W x SP_TILE_H pixel tiles, each with a bin
// of u_bin_capacity entries:
//   SP_STAGE 0 (a particle an invocation): the cull of sprite.vert (lost,
//               back-facing, the point clipped), the disc (centre snapped to
//               1/256 px, the diameter gl_PointSize clamped to the point
//               size range), the 24-bit window depth and the disc's colour
//               (sprite.frag's arithmetic, one colour a disc, for the
//               camera mode SP_MODE the program is built for) into a
//               per-particle record; a packed entry (centre, half size,
//               depth, index) into the bin of each tile its pixel box
//               touches (a slot by atomicAdd on the tile's count; order
//               within a bin: any);
//   SP_STAGE 1 (a tile a work group, a column of the tile an invocation):
//               every invocation walks the tile's bin (all read the same
//               entry: no per-pixel atomics, no divergent loads; one read
//               serves the SP_TILE_H pixels of the column) and keeps in
//               registers the front-most covering disc of each pixel (least
//               depth, GL_LESS; the lowest index among equal depths, as the
//               point draw in index order keeps the first), then writes its
//               colour once (a pixel no disc covers keeps the clear's
//               background); a tile with an empty bin writes nothing. A tile whose count ran past its bin walks
//               every particle instead (same image, slower).
// The counts are zeroed before stage 0 (glClearBufferData), the target
// cleared to the background before stage 1 (glClearTexImage).
#if SP_STAGE == 1
layout(local_size_x = SP_TILE_W) in;     // a column of the tile an invocation: one SIMD row on llvmpipe
#else
layout(local_size_x = SP_LOCAL_X) in;
#endif

uniform ivec2 u_target_size;
uniform int u_tiles_x;           // tiles across: ceil(width / SP_TILE_W)
uniform int u_count;             // particles
uniform uint u_bin_capacity;     // entries a tile's bin holds

const ivec2 TILE = ivec2(SP_TILE_W, SP_TILE_H);

layout(std430, binding = 0) buffer Count { uint count[]; };     // discs a tile (zeroed before stage 0)
layout(std430, binding = 1) buffer Disc { vec4 disc[]; };       // centre x, y (px), half size (px; < 0: culled), depth
layout(std430, binding = 2) buffer Colour { vec4 colour[]; };

// the pixels whose centres lie in the point's square (w - r, w + r]
void pixel_box(vec2 w, float half_size, out ivec2 lo, out ivec2 hi)
{
    lo = max(ivec2(floor(w - half_size - 0.5)) + 1, ivec2(0));
    hi = min(ivec2(floor(w + half_size - 0.5)), u_target_size - 1);
}

#if SP_STAGE == 0
// the bins, written as an image (one store an entry; llvmpipe stores a
// storage-buffer vector a component at a time); tile t's bin holds entries
// [t * u_bin_capacity, (t + 1) * u_bin_capacity)
layout(rgba32ui, binding = 1) uniform writeonly uimageBuffer u_bins_out;
uniform sampler2D u_position;
uniform sampler2D u_normal;
uniform sampler2D u_velocity;
uniform sampler2D u_repulsion;   // w: density sigma (mode 2)
uniform ivec2 u_state_size;
uniform mat4 u_view;
uniform mat4 u_projection;
uniform float u_sprite_radius;   // world units
uniform float u_max_point_size;  // GL_POINT_SIZE_RANGE's upper end (the sprite path's clamp)
uniform vec3 u_eye;
uniform vec3 u_light_dir;
uniform vec3 u_colour;
uniform float u_threshold;
uniform float u_density_ref;

vec3 residual_colour(float r)
{
    float t = clamp((log(max(r, 1e-6)) / log(10.0) + 6.0) / 6.0, 0.0, 1.0);
    return mix(vec3(0.1, 0.2, 0.9), vec3(0.95, 0.1, 0.1), t);
}

// sprite.frag's colour of particle i's disc, for the camera mode the
// program was built for (SP_MODE: llvmpipe would run every mode's branch)
vec4 shade(ivec2 t, vec3 v_normal, vec3 v_to_eye)
{
#if SP_MODE == 2
    float F = texelFetch(u_repulsion, t, 0).w;
    return F < 0.0 ? vec4(0.6, 0.6, 0.6, 1.0)
                   : vec4(mix(vec3(0.1, 0.2, 0.9), vec3(0.95, 0.1, 0.1), clamp(F / u_density_ref, 0.0, 1.0)), 1.0);
#elif SP_MODE == 1
    float F = texelFetch(u_velocity, t, 0).w;
    return vec4(residual_colour(abs(F - u_threshold) / u_threshold), 1.0);
#else
    vec3 n = dot(v_normal, v_normal) > 0.0 ? normalize(v_normal) : v_to_eye;
    if (dot(n, v_to_eye) < 0.0) n = -n;
    float diff = max(dot(n, u_light_dir), 0.0);
    vec3 hv = normalize(u_light_dir + v_to_eye);
    float spec = pow(max(dot(n, hv), 0.0), 32.0);
    return vec4(u_colour * (0.25 + 0.75 * diff) + vec3(0.35 * spec), 1.0);
#endif
}

void main()
{
    int i = int(gl_GlobalInvocationID.x);
    if (i >= u_count) return;
    ivec2 t = ivec2(i % u_state_size.x, i / u_state_size.x);
    vec4 p = texelFetch(u_position, t, 0);
    vec3 n = texelFetch(u_normal, t, 0).xyz;
    vec3 to_eye = normalize(u_eye - p.xyz);
    vec4 c = u_projection * u_view * vec4(p.xyz, 1.0);
    bool culled = mod(p.w, 4.0) == 1.0                                  // lost
               || (dot(n, n) > 0.0 && dot(n, to_eye) < -0.2)           // back-facing (sprite.vert)
               || any(greaterThan(abs(c.xyz), vec3(c.w)));             // the point is clipped
    if (culled) {
        disc[i] = vec4(0.0, 0.0, -1.0, 0.0);
        return;
    }
    float size = clamp(u_sprite_radius * u_projection[1][1] * float(u_target_size.y) / max(c.w, 1e-6),
                       1.0, u_max_point_size);
    vec3 ndc = c.xyz / c.w;
    vec2 half_target = 0.5 * vec2(u_target_size);
    vec2 w = round((ndc.xy * half_target + half_target) * 256.0) / 256.0;   // the 1/256 px snap
    float key = round(clamp(ndc.z * 0.5 + 0.5, 0.0, 1.0) * 16777215.0);     // exact in a float
    // the half size's lowest 8 mantissa bits carry the depth's top 8 in a
    // bin entry (below: a relative change under 2^-15, the same in every use)
    float half_size = uintBitsToFloat(floatBitsToUint(0.5 * size) & 0xffffff00u);
    disc[i] = vec4(w, half_size, key);
    // a bin entry: the centre in 1/256 px (exact: the snap; < 2^24 for
    // targets under 65536 px), the half size, the 24-bit depth, the index
    uint k24 = uint(key);
    uvec4 entry = uvec4(uint(w.x * 256.0) | (k24 << 24), uint(w.y * 256.0) | ((k24 >> 8) << 24),
                        floatBitsToUint(half_size) | (k24 >> 16), uint(i));
    colour[i] = shade(t, n, to_eye);
    ivec2 lo, hi;
    pixel_box(w, half_size, lo, hi);
    if (any(greaterThan(lo, hi))) return;
    ivec2 tlo = lo / TILE, thi = hi / TILE;
    // one loop over the box's tiles, not a loop of rows of them: a SIMD
    // row of invocations runs the most tiles of its lanes, not the most rows
    // times the most columns (measured: about 1-3 ms less at 65536)
    int nx = thi.x - tlo.x + 1, nt = nx * (thi.y - tlo.y + 1);
    for (int k = 0; k < nt; ++k) {
        uint tile = uint((tlo.y + k / nx) * u_tiles_x + tlo.x + k % nx);
        uint slot = atomicAdd(count[tile], 1u);
        if (slot < u_bin_capacity) imageStore(u_bins_out, int(tile * u_bin_capacity + slot), entry);
    }
}

#else
uniform usamplerBuffer u_bins;
uniform samplerBuffer u_disc;
uniform samplerBuffer u_colours;
uniform vec4 u_background;
layout(SP_TARGET_FORMAT, binding = 0) uniform writeonly image2D u_target;

// The rows a column keeps, written out (a loop over an array would leave
// the array in memory on llvmpipe: NIR does not unroll a loop this long).
#if SP_TILE_H == 8
#define SP_ROWS(X) X(0) X(1) X(2) X(3) X(4) X(5) X(6) X(7)
#elif SP_TILE_H == 16
#define SP_ROWS(X) X(0) X(1) X(2) X(3) X(4) X(5) X(6) X(7) X(8) X(9) X(10) X(11) X(12) X(13) X(14) X(15)
#else
#error SP_TILE_H must be 8 or 16
#endif
#define SP_DECLARE(r) float key##r = 16777216.0; int best##r = -1;     // beyond every 24-bit depth
#define SP_TEST(r)                                                                                  \
    {                                                                                               \
        float qy = q0.y + float(r);                                                                 \
        bool wins = qy * qy <= rem && qy > -d.z && (d.w < key##r || (d.w == key##r && j < best##r));  \
        key##r = wins ? d.w : key##r;                                                               \
        best##r = wins ? j : best##r;                                                               \
    }
// one disc d (centre, half size, depth) of index j against the column's rows
#define SP_CANDIDATE                                                                                \
    {                                                                                               \
        vec2 q0 = centre0 - d.xy;                                                                   \
        float rem = d.z > 0.0 && q0.x > -d.z ? d.z * d.z - q0.x * q0.x : -1.0;                      \
        SP_ROWS(SP_TEST)                                                                            \
    }
#define SP_STORE(r)                                                                                 \
    {                                                                                               \
        ivec2 px = px0 + ivec2(0, r);                                                               \
        if (best##r >= 0 && all(lessThan(px, u_target_size)))                                      \
            imageStore(u_target, px, texelFetch(u_colours, best##r));                               \
    }

void main()
{
    int tile = int(gl_WorkGroupID.y) * u_tiles_x + int(gl_WorkGroupID.x);
    uint filled = count[tile];
    if (filled == 0u) return;     // no disc: the background of the clear before
    int b = tile * int(u_bin_capacity);
    ivec2 px0 = ivec2(gl_WorkGroupID.xy) * TILE + ivec2(gl_LocalInvocationID.x, 0);
    vec2 centre0 = vec2(px0) + 0.5;
    // each invocation keeps a column of SP_TILE_H pixels: one read of a bin
    // entry serves the whole tile
    SP_ROWS(SP_DECLARE)
    // sprite.frag's disc inside the point's square (w - r, w + r] (SP_CANDIDATE):
    // the rows of this column whose centres lie in the disc (q0.x > -r: the
    // square's open left edge; qy > -r in SP_TEST: its open lower edge).
    // A tile whose bin overflowed walks every particle.
    if (filled > u_bin_capacity) {
        for (int j = 0; j < u_count; ++j) {
            vec4 d = texelFetch(u_disc, j);
            SP_CANDIDATE
        }
    } else {
        // the entries in order: no dependent fetch of a particle's record
        for (int k = 0; k < int(filled); ++k) {
            uvec4 e = texelFetch(u_bins, b + k);
            int j = int(e.w);
            vec4 d = vec4(vec2(e.xy & 0xffffffu) / 256.0, uintBitsToFloat(e.z & 0xffffff00u),
                          float((e.x >> 24) | ((e.y >> 24) << 8) | ((e.z & 0xffu) << 16)));
            SP_CANDIDATE
        }
    }
    SP_ROWS(SP_STORE)
}
#endif

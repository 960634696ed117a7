// pass2_scatter.comp - a benchmark prototype, not a pipeline option: pass 2
// of the image-space search (3.6.4, Figure 21 step 2, Figure 20) by compute,
// outside the Shader Model 3.0 profile: a compute stage, storage-buffer
// atomics, integer arithmetic (docs/COMPUTE.md "Pass 2 by compute"). Each
// base particle walks the pixels of its disc (the pass-2 sprite's: radius
// h' pixels_per_unit + SP_DISC_MARGIN around its snapped window position)
// and adds Eq 46's force -c grad W_spiky(p_j - p_i, h') and Eq 45's density
// c W_spiky(p_j - p_i, h') to the per-pixel sums of the particle j that
// pass 1 stored there (if j != i and |p_j - p_i| < h'), by atomicAdd:
//   SP_FLOAT_ATOMICS 1: on floats (GL_NV_shader_atomic_float);
//   SP_FLOAT_ATOMICS 0: on int32 fixed point, round(v u_scale) per term.
//   SP_COUNT 1: also counts the contributions per pixel (the fixed-point
//               overflow check; not in the timed runs).
//   SP_STAGE 0: clears the sums (one invocation per uint);
//   SP_STAGE 1: the scatter (one invocation per base particle);
//   SP_STAGE 2: writes the sums as floats into the RGBA32F target (one
//               invocation per pixel), where the scatter pass's blend
//               target would hold them.
#if SP_FLOAT_ATOMICS
#extension GL_NV_shader_atomic_float : require
#endif
layout(local_size_x = SP_LOCAL_X, local_size_y = SP_LOCAL_Y) in;

uniform sampler2D u_position;
uniform sampler2D u_image;     // pass 1: position, index (index < 0: empty)
uniform ivec2 u_state_size;
uniform int u_count;           // particles (stage 1), uints (stage 0) or pixels (stage 2)
uniform mat4 u_ortho;
uniform ivec2 u_image_size;
uniform float u_radius;        // h'
uniform float u_strength;      // c of Eq 45-46
uniform float u_pixels_per_unit;
uniform float u_scale;         // fixed point: units per 1

#if SP_FLOAT_ATOMICS
layout(std430, binding = 0) buffer Sums { float sums[]; };
#else
layout(std430, binding = 0) buffer Sums { int sums[]; };
#endif
layout(std430, binding = 1) buffer Counts { uint counts[]; };
layout(rgba32f, binding = 0) uniform writeonly image2D u_target;

const float SP_PI = 3.14159265358979;
const float SP_DISC_MARGIN = 0.72;   // as repulsion.frag

void add(uint at, float v)
{
#if SP_FLOAT_ATOMICS
    atomicAdd(sums[at], v);
#else
    atomicAdd(sums[at], int(round(v * u_scale)));
#endif
}

void main()
{
    int i = int(gl_GlobalInvocationID.x);
    if (i >= u_count) return;
#if SP_STAGE == 0
#if SP_FLOAT_ATOMICS
    sums[i] = 0.0;
#else
    sums[i] = 0;
#endif
    if (i < u_count / 4) counts[i] = 0u;
#elif SP_STAGE == 2
    ivec2 px = ivec2(i % u_image_size.x, i / u_image_size.x);
    uint b = 4u * uint(i);
#if SP_FLOAT_ATOMICS
    vec4 v = vec4(sums[b], sums[b + 1u], sums[b + 2u], sums[b + 3u]);
#else
    vec4 v = vec4(float(sums[b]), float(sums[b + 1u]), float(sums[b + 2u]), float(sums[b + 3u])) / u_scale;
#endif
    imageStore(u_target, px, v);
#else
    vec4 p = texelFetch(u_position, ivec2(i % u_state_size.x, i / u_state_size.x), 0);
    if (mod(p.w, 4.0) == 1.0) return;                     // lost: repulsion.vert clips it
    vec4 c = u_ortho * vec4(p.xyz, 1.0);
    if (any(greaterThan(abs(c.xyz), vec3(c.w)))) return;
    vec2 half_size = 0.5 * vec2(u_image_size);
    vec2 w = round((c.xy / c.w * half_size + half_size) * 256.0) / 256.0;   // the rasteriser's snap
    float rpx = u_radius * u_pixels_per_unit;
    float reach = rpx + SP_DISC_MARGIN;
    ivec2 lo = max(ivec2(floor(w - reach)), ivec2(0));
    ivec2 hi = min(ivec2(ceil(w + reach)), u_image_size - 1);
    float k6 = 1.0 / (SP_PI * pow(u_radius, 6.0));
    float h2 = u_radius * u_radius;
    for (int y = lo.y; y <= hi.y; ++y)
        for (int x = lo.x; x <= hi.x; ++x) {
            vec2 off = vec2(x, y) + 0.5 - w;
            if (dot(off, off) > reach * reach) continue;
            vec4 q = texelFetch(u_image, ivec2(x, y), 0);
            if (q.w < 0.0 || q.w == float(i)) continue;   // empty, or the base particle itself
            vec3 d = q.xyz - p.xyz;                        // p_j - p_i
            float r2 = dot(d, d);
            if (r2 >= h2) continue;
            float r = sqrt(r2);
            float qh = u_radius - r;
            // Eq 46: -c grad W_spiky = c 45 / (pi h^6) (h - r)^2 d / r (0 at r = 0); Eq 45: c W_spiky
            vec3 f = r > 0.0 ? (u_strength * 45.0 * k6 * qh * qh / r) * d : vec3(0.0);
            float dens = u_strength * 15.0 * k6 * qh * qh * qh;
            uint at = 4u * uint(y * u_image_size.x + x);
            add(at, f.x);
            add(at + 1u, f.y);
            add(at + 2u, f.z);
            add(at + 3u, dens);
#if SP_COUNT
            atomicAdd(counts[at / 4u], 1u);
#endif
        }
#endif
}

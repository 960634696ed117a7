// raster.comp - the display render of csrc/render.c (glsl/sprite.*) by
// compute rasterisation, outside the Shader Model 3.0 profile (integer
// atomics on storage buffers, image stores; docs/SM3_PROFILE.md, DEVIATIONS
// N-COMPUTE-RENDER), after Schuetz, Kerbl and Wimmer 2021:
//   SP_STAGE 0: each visible particle (not lost, not back-facing: the cull
//               of sprite.vert) covers the pixels whose centres lie in its
//               disc (the point sprite of diameter gl_PointSize, minus the
//               corners sprite.frag discards) and keeps the front-most
//               24-bit depth per pixel by atomicMin (GL_LESS);
//   SP_STAGE 1: a particle at a pixel's minimum depth offers its index
//               (atomicMin: the lowest index wins, as the draw order does);
//   SP_STAGE 2: each particle shades its disc once as sprite.frag does
//               (the normal and the eye direction are the point's: one
//               colour a disc) and writes it to the pixels it won; the
//               target was cleared to the background before stage 0; the
//               keys of those pixels back to empty. Work per disc pixel,
//               none per empty pixel.
layout(local_size_x = SP_LOCAL_X, local_size_y = SP_LOCAL_Y) in;

uniform sampler2D u_position;
uniform sampler2D u_normal;
uniform sampler2D u_velocity;
uniform sampler2D u_repulsion;   // w: density sigma (mode 2)
uniform ivec2 u_state_size;
uniform int u_count;
uniform mat4 u_view;
uniform mat4 u_projection;
uniform ivec2 u_target_size;
uniform float u_sprite_radius;   // world units
uniform float u_max_point_size;  // GL_POINT_SIZE_RANGE's upper end (the sprite path's clamp)
uniform vec3 u_eye;
uniform vec3 u_light_dir;
uniform vec3 u_colour;
uniform float u_mode;
uniform float u_threshold;
uniform float u_density_ref;

layout(std430, binding = 0) buffer Depth { uint depth_key[]; };
layout(std430, binding = 1) buffer Index { uint index_key[]; };
layout(SP_TARGET_FORMAT, binding = 0) uniform writeonly image2D u_target;

const uint EMPTY = 0xffffffffu;

ivec2 texel(int i) { return ivec2(i % u_state_size.x, i / u_state_size.x); }

vec3 residual_colour(float r)
{
    float t = clamp((log(max(r, 1e-6)) / log(10.0) + 6.0) / 6.0, 0.0, 1.0);
    return mix(vec3(0.1, 0.2, 0.9), vec3(0.95, 0.1, 0.1), t);
}

// sprite.frag's colour of particle i's disc
vec4 shade(ivec2 t, vec3 v_normal, vec3 v_to_eye)
{
    if (u_mode > 1.5) {
        float F = texelFetch(u_repulsion, t, 0).w;
        return F < 0.0 ? vec4(0.6, 0.6, 0.6, 1.0)
                       : vec4(mix(vec3(0.1, 0.2, 0.9), vec3(0.95, 0.1, 0.1), clamp(F / u_density_ref, 0.0, 1.0)), 1.0);
    }
    if (u_mode > 0.5) {
        float F = texelFetch(u_velocity, t, 0).w;
        return vec4(residual_colour(abs(F - u_threshold) / u_threshold), 1.0);
    }
    vec3 n = dot(v_normal, v_normal) > 0.0 ? normalize(v_normal) : v_to_eye;
    if (dot(n, v_to_eye) < 0.0) n = -n;
    float diff = max(dot(n, u_light_dir), 0.0);
    vec3 hv = normalize(u_light_dir + v_to_eye);
    float spec = pow(max(dot(n, hv), 0.0), 32.0);
    return vec4(u_colour * (0.25 + 0.75 * diff) + vec3(0.35 * spec), 1.0);
}

void main()
{
    int i = int(gl_GlobalInvocationID.x);
    if (i >= u_count) return;
    vec4 p = texelFetch(u_position, texel(i), 0);
    if (mod(p.w, 4.0) == 1.0) return;                          // lost
    ivec2 t = texel(i);
    vec3 n = texelFetch(u_normal, t, 0).xyz;
    vec3 to_eye = normalize(u_eye - p.xyz);
    if (dot(n, n) > 0.0 && dot(n, to_eye) < -0.2) return;      // back-facing (sprite.vert)
    vec4 c = u_projection * u_view * vec4(p.xyz, 1.0);
    if (any(greaterThan(abs(c.xyz), vec3(c.w)))) return;       // the point is clipped
    float size = clamp(u_sprite_radius * u_projection[1][1] * float(u_target_size.y) / max(c.w, 1e-6),
                       1.0, u_max_point_size);
    vec3 ndc = c.xyz / c.w;
    vec2 half_target = 0.5 * vec2(u_target_size);
    vec2 w = round((ndc.xy * half_target + half_target) * 256.0) / 256.0;   // the 1/256 px snap
    uint key = uint(round(clamp(ndc.z * 0.5 + 0.5, 0.0, 1.0) * 16777215.0));
    float half_size = 0.5 * size;
    // pixels whose centres lie in the point's square (w - r, w + r]
    ivec2 lo = max(ivec2(floor(w - half_size - 0.5)) + 1, ivec2(0));
    ivec2 hi = min(ivec2(floor(w + half_size - 0.5)), u_target_size - 1);
    float r2 = half_size * half_size;
#if SP_STAGE == 2
    vec4 colour = shade(t, n, to_eye);
#endif
    for (int y = lo.y; y <= hi.y; ++y) {
        for (int x = lo.x; x <= hi.x; ++x) {
            vec2 d = vec2(x, y) + 0.5 - w;
            if (dot(d, d) > r2) continue;                      // sprite.frag's discard
            uint at = uint(y * u_target_size.x + x);
#if SP_STAGE == 0
            if (key < depth_key[at]) atomicMin(depth_key[at], key);   // an atomic only where it may win
#elif SP_STAGE == 1
            if (depth_key[at] == key) atomicMin(index_key[at], uint(i));
#else
            if (index_key[at] == uint(i)) {
                imageStore(u_target, ivec2(x, y), colour);
                depth_key[at] = EMPTY;
                index_key[at] = EMPTY;
            }
#endif
        }
    }
}

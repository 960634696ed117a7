// raycast.frag - the iso-surface F = T (Eq 43, Eq 24) ray-cast at a camera,
// through the spatial hash (3.6.2-3.6.3, atom_lookup.glsl): the reference
// picture of what the surface particles should cover (coverage of
// the visible iso-surface pixels). Not a thesis pass; nothing in the frame
// loop runs it. Each fragment marches its view ray through the sphere that
// holds every point with F > 0, in steps of u_step, and stops at the first
// sample with F >= T; the crossing is refined by bisection. Output:
// (1 where the ray hits the surface else 0, ray parameter t of the hit,
// F there, march steps taken). Float arithmetic, float loop counters.
#include "kernels.glsl"
#include "hash.glsl"
#include "atom_lookup.glsl"

uniform vec2 u_target_size;
uniform vec3 u_eye;
uniform vec3 u_forward;         // unit view direction
uniform vec3 u_right;           // unit, the camera's x
uniform vec3 u_up;              // unit, the camera's y
uniform vec2 u_tan;             // tan(fov_y / 2) * aspect, tan(fov_y / 2)
uniform float u_near;
uniform vec3 u_centre;          // the sphere that holds F > 0
uniform float u_bound;
uniform float u_step;           // march step, world units
uniform float u_max_steps;      // march steps allowed (the loop budget)
uniform float u_radius;         // h of Eq 43
uniform float u_scale;          // c of Eq 43
uniform float u_threshold;      // T

out vec4 o_hit;

float g_F;

void sp_visit_atom(vec3 p, vec3 a, vec3 v)
{
    vec3 d = p - a;
    if (dot(d, d) < u_radius * u_radius) g_F += u_scale * sp_surface_w(d, u_radius);
}

float sp_field(vec3 p)
{
    g_F = 0.0;
    sp_for_each_atom(p);
    return g_F;
}

void main()
{
    vec2 ndc = gl_FragCoord.xy / u_target_size * 2.0 - 1.0;
    vec3 dir = normalize(u_forward + ndc.x * u_tan.x * u_right + ndc.y * u_tan.y * u_up);
    // the ray inside the bounding sphere, beyond the near plane
    vec3 oc = u_eye - u_centre;
    float b = dot(oc, dir);
    float disc = b * b - (dot(oc, oc) - u_bound * u_bound);
    o_hit = vec4(0.0, -1.0, 0.0, 0.0);
    if (disc <= 0.0) return;
    float root = sqrt(disc);
    float t_near = u_near / dot(dir, u_forward);
    float t = max(-b - root, t_near);
    float t_end = -b + root;
    float steps = 0.0;
    for (float i = 0.0; i < u_max_steps; i += 1.0) {
        if (t > t_end) break;
        steps += 1.0;
        float F = sp_field(u_eye + t * dir);
        if (F >= u_threshold) {
            // bisection between the last sample below T and this one
            float lo = max(t - u_step, t_near), hi = t;
            for (float k = 0.0; k < 8.0; k += 1.0) {
                float mid = 0.5 * (lo + hi);
                if (sp_field(u_eye + mid * dir) >= u_threshold) hi = mid; else lo = mid;
            }
            o_hit = vec4(1.0, hi, sp_field(u_eye + hi * dir), steps);
            return;
        }
        t += u_step;
    }
    o_hit = vec4(0.0, -1.0, 0.0, steps);
}

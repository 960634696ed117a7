// test_approx.frag - the lens geometry of glsl/ama.glsl on one distance per
// texel, for tests/study/test_approx.py. The texel's x is d, the
// distance between the particle (sphere radius u_radius) and the grid cell
// sphere's centre (radius u_sphere_radius).
//   mode 0: (V, t, dV/dd, dt/dd) of sp_lens
//   mode 1: (I, dI/dd, 0, 0) of sp_lens_kernel, the kernel integrated over the lens
#define SP_APPROX 1
#include "kernels.glsl"
#include "addressing.glsl"

uniform float u_radius;
uniform float u_scale;
void sp_add_term(float F, vec3 g, vec3 v) {}

#include "cell_records.glsl"
#include "ama.glsl"

uniform sampler2D points;
uniform int mode;
out vec4 result;

void main()
{
    float d = texelFetch(points, ivec2(gl_FragCoord.xy), 0).x;
    if (mode == 0) {
        float V, t, dV, dt;
        sp_lens(d, u_radius, u_sphere_radius, V, t, dV, dt);
        result = vec4(V, t, dV, dt);
    } else {
        float I, dI;
        sp_lens_kernel(d, u_radius, u_sphere_radius, u_radius, I, dI);
        result = vec4(I, dI, 0.0, 0.0);
    }
}

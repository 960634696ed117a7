// testpattern.frag - the foundation's `make run` image: gradients, a grid
// and discs, rendered through the whole stack (context, program loader with
// includes, float target, readback, PNG).
#include "testpattern_lib.glsl"
uniform vec2 size;
out vec4 result;
void main()
{
    vec2 uv = gl_FragCoord.xy / size;
    vec3 c = vec3(uv.x, uv.y, 1.0 - uv.x);
    c *= grid_line(gl_FragCoord.xy, 32.0);
    c = mix(c, vec3(1.0), disc(uv, vec2(0.5), 0.25));
    result = vec4(c, 1.0);
}

// test_sm3_bad.frag - leaves the Shader Model 3.0 profile on purpose, once
// per rule, for tests/study/test_sm3_profile.py (the checker must name each rule
// at its line). Never compiled by the library. What is in comments
// (x << 1, uint, texelFetch) or under #if 0 must not count.
#include "kernels.glsl"
uniform sampler2D u_data;
flat in float v_flat;
layout(location = 0) out vec4 o0;
layout(location = 1) out vec4 o1;
layout(location = 2) out vec4 o2;
layout(location = 3) out vec4 o3;
layout(location = 4) out vec4 o4;
#if 0
uint never_compiled;
#endif
float deep(float x)
{
    for (float a = 0.0; a < 2.0; a += 1.0)
        for (float b = 0.0; b < 2.0; b += 1.0)
            for (float c = 0.0; c < 2.0; c += 1.0)
                x += a + b + c;
    return x;
}
void main()
{
    int i = 3;
    float bits = float(i << 1);
    vec4 t = texelFetch(u_data, ivec2(gl_FragCoord.xy), 0);
    float p = float(gl_PrimitiveID);
    float s = 0.0;
    for (float k = 0.0; k < 2.0; k += 1.0)
        for (float m = 0.0; m < 2.0; m += 1.0)
            s += deep(k + m);
    for (int j = 0; j < 4; ++j) s += float(j);
    o0 = t + vec4(bits + p + s + v_flat + SP_PI);
    o1 = o0; o2 = o0; o3 = o0; o4 = o0;
}

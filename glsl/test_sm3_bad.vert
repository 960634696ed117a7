// test_sm3_bad.vert - leaves the Shader Model 3.0 profile on purpose (see
// test_sm3_bad.frag): gl_VertexID, more than 4 vertex samplers, more than 10
// varyings, an unsigned literal.
uniform sampler2D u0;
uniform sampler2D u1;
uniform sampler2D u2;
uniform sampler2D u3;
uniform sampler2D u4;
out vec4 v0; out vec4 v1; out vec4 v2; out vec4 v3; out vec4 v4; out vec4 v5;
out vec4 v6; out vec4 v7; out vec4 v8; out vec4 v9; out vec4 v10;
void main()
{
    float k = float(gl_VertexID) + float(7u);
    vec4 t = texture(u0, vec2(k)) + texture(u1, vec2(k)) + texture(u2, vec2(k))
           + texture(u3, vec2(k)) + texture(u4, vec2(k));
    v0 = t; v1 = t; v2 = t; v3 = t; v4 = t; v5 = t; v6 = t; v7 = t; v8 = t; v9 = t; v10 = t;
    gl_Position = t;
}

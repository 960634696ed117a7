// fullscreen.vert - one triangle that covers the whole target, its corners
// (-1,-1), (3,-1), (-1,3) read from a vertex buffer (csrc/context.c): the
// "GPGPU by rendering" quad. Each fragment then is one texel of the target.
// (No gl_VertexID: Shader Model 3.0 had none, docs/SM3_PROFILE.md.)
in vec2 a_corner;
void main()
{
    gl_Position = vec4(a_corner, 0.0, 1.0);
}

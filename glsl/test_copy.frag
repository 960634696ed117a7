// test_copy.frag - copies a source texture texel for texel through texture()
// at texel centres with nearest filtering (the Shader Model 3.0 read).
uniform sampler2D source;
out vec4 result;
void main()
{
    vec2 size = vec2(textureSize(source, 0));
    result = texture(source, gl_FragCoord.xy / size);
}

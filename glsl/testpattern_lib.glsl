// testpattern_lib.glsl - helpers of testpattern.frag (and the include test).
float grid_line(vec2 px, float spacing)
{
    vec2 f = mod(px, spacing);
    return (f.x < 1.0 || f.y < 1.0) ? 0.25 : 1.0;
}
float disc(vec2 uv, vec2 c, float r) { return length(uv - c) < r ? 1.0 : 0.0; }

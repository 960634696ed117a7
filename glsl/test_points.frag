// test_points.frag - a disc inscribed in the point sprite (gl_PointCoord),
// the shape of the thesis' point-sprite discs (3.6.4, Figure 20).
uniform vec4 value;
out vec4 result;
void main()
{
    vec2 d = gl_PointCoord * 2.0 - 1.0;
    if (dot(d, d) > 1.0) discard;
    result = value;
}

// test_points.vert - point sprites at given pixel centres, for the coverage
// test. Point i sits at centres[i] (pixels) with diameter point_size.
uniform vec2 target_size;
uniform vec2 centre;
uniform float point_size;
void main()
{
    gl_Position = vec4(centre / target_size * 2.0 - 1.0, 0.0, 1.0);
    gl_PointSize = point_size;
}

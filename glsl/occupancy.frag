// occupancy.frag - one particle in its occupancy bucket (occupancy.vert).
layout(location = 0) out vec4 o_count;

void main()
{
    o_count = vec4(1.0);
}

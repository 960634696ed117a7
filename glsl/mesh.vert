// mesh.vert - a vertex of a triangle mesh (csrc/mesh.c: a peer's surface,
// splashsurf's, drawn through the particles' camera).
layout(location = 0) in vec3 a_position;
uniform mat4 u_view;
uniform mat4 u_projection;
out vec3 v_world;

void main()
{
    v_world = a_position;
    gl_Position = u_projection * u_view * vec4(a_position, 1.0);
}

// mesh.frag - flat shading of a mesh triangle, its normal from the
// screen-space derivatives of the world position, lit as sprite.frag lights
// a particle's disc (ambient + Lambert + Blinn-Phong, both sides).
uniform vec3 u_eye;
uniform vec3 u_light_dir;
uniform vec3 u_colour;
in vec3 v_world;
out vec4 result;

void main()
{
    vec3 n = cross(dFdx(v_world), dFdy(v_world));
    vec3 to_eye = normalize(u_eye - v_world);
    n = dot(n, n) > 0.0 ? normalize(n) : to_eye;
    if (dot(n, to_eye) < 0.0) n = -n;
    float diff = max(dot(n, u_light_dir), 0.0);
    vec3 hv = normalize(u_light_dir + to_eye);
    float spec = pow(max(dot(n, hv), 0.0), 32.0);
    result = vec4(u_colour * (0.25 + 0.75 * diff) + vec3(0.35 * spec), 1.0);
}

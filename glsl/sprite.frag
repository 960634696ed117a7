// sprite.frag - a particle drawn as a disc facing the surface normal:
// ambient + Lambert diffuse + Blinn-Phong specular; or, in mode 1, the
// residual |F - T| / T on a log scale (blue 1e-6 .. red 1).
uniform vec3 u_light_dir;
uniform vec3 u_colour;
uniform float u_mode;
uniform float u_threshold;
uniform float u_density_ref;

in vec3 v_normal;
in vec3 v_to_eye;
in float v_F;
out vec4 result;

vec3 residual_colour(float r)
{
    float t = clamp((log(max(r, 1e-6)) / log(10.0) + 6.0) / 6.0, 0.0, 1.0);
    return mix(vec3(0.1, 0.2, 0.9), vec3(0.95, 0.1, 0.1), t);
}

void main()
{
    vec2 d = gl_PointCoord * 2.0 - 1.0;
    if (dot(d, d) > 1.0) discard;
    if (u_mode > 1.5) {          // Figure 36: density, grey where unknown (hidden in pass 1)
        result = v_F < 0.0 ? vec4(0.6, 0.6, 0.6, 1.0)
                           : vec4(mix(vec3(0.1, 0.2, 0.9), vec3(0.95, 0.1, 0.1), clamp(v_F / u_density_ref, 0.0, 1.0)), 1.0);
        return;
    }
    if (u_mode > 0.5) {
        result = vec4(residual_colour(abs(v_F - u_threshold) / u_threshold), 1.0);
        return;
    }
    vec3 n = dot(v_normal, v_normal) > 0.0 ? normalize(v_normal) : v_to_eye;
    if (dot(n, v_to_eye) < 0.0) n = -n;   // light the side that faces the camera
    float diff = max(dot(n, u_light_dir), 0.0);
    vec3 hv = normalize(u_light_dir + v_to_eye);
    float spec = pow(max(dot(n, hv), 0.0), 32.0);
    result = vec4(u_colour * (0.25 + 0.75 * diff) + vec3(0.35 * spec), 1.0);
}

// sprite.vert - one point sprite per surface particle for display. The
// particle's texel is found from its index attribute a_index (csrc/draw.c;
// Shader Model 3.0 had no gl_VertexID) and read with a vertex texture fetch
// (float textures in the vertex stage: Shader Model 3.0). Lost particles
// (status 1) are moved outside the clip volume.
#include "particle_state.glsl"

uniform sampler2D u_position;
uniform sampler2D u_normal;
uniform sampler2D u_velocity;
uniform sampler2D u_repulsion;   // w: density sigma (mode 2)
uniform float u_mode;
uniform mat4 u_view;
uniform mat4 u_projection;
uniform float u_viewport_height;
uniform float u_sprite_radius;   // world units
uniform vec3 u_eye;
in float a_index;

out vec3 v_normal;
out vec3 v_to_eye;
out float v_F;       // F (mode 1) or sigma (mode 2)

void main()
{
    vec2 uv = sp_particle_uv(a_index);
    vec4 p = texture(u_position, uv);
    v_normal = texture(u_normal, uv).xyz;
    v_F = u_mode > 1.5 ? texture(u_repulsion, uv).w : texture(u_velocity, uv).w;
    v_to_eye = normalize(u_eye - p.xyz);
    vec4 clip = u_projection * u_view * vec4(p.xyz, 1.0);
    // Diameter in pixels of a sphere of radius r at clip depth w.
    gl_PointSize = max(1.0, u_sprite_radius * u_projection[1][1] * u_viewport_height / max(clip.w, 1e-6));
    // Lost particles are not drawn; nor are discs whose normal faces away
    // from the eye (the back of a closed surface, hidden by its front: this
    // halves the fragments). A small tolerance keeps silhouettes closed.
    bool back = dot(v_normal, v_normal) > 0.0 && dot(v_normal, v_to_eye) < -0.2;
    gl_Position = (sp_is_lost(p.w) || back) ? vec4(2.0, 2.0, 2.0, 1.0) : clip;
}

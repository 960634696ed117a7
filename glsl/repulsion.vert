// repulsion.vert - pass 2 (3.6.4, Figure 21 step 2, Figures 19-20): one
// point sprite per base particle, large enough to contain the projection
// of its sphere of radius h' (the disc of Figure 19): the fewest pixels
// that hold every pixel centre within h' pixels_per_unit + 1/2 (+ the
// rasteriser's 1/512-pixel snap of either point) per axis of the centre,
// ceil(2 h'_px + 1 + 1/64) on a side (was 2 ceil(h'_px) + 2, up
// to 2 pixels wider).
#include "particle_state.glsl"
#include "projection.glsl"

uniform sampler2D u_position;
in float a_index;      // the particle's number (csrc/draw.c: no gl_VertexID in SM 3.0)
uniform float u_radius;          // h'
uniform float u_pixels_per_unit; // of the position image

out vec4 v_base;                 // base particle position, index
out vec2 v_disc;                 // (sprite size, disc radius) in pixels: one value per
                                 // point, so interpolation keeps it (no `flat` in SM 3.0)

void main()
{
    float index = a_index;
    vec4 p = texture(u_position, sp_particle_uv(index));
    v_base = vec4(p.xyz, index);
    gl_PointSize = ceil(2.0 * u_radius * u_pixels_per_unit + 1.0 + 1.0 / 64.0);
    v_disc = vec2(gl_PointSize, u_radius * u_pixels_per_unit);
    gl_Position = sp_is_lost(p.w) ? vec4(2.0, 2.0, 2.0, 1.0) : sp_ortho_clip(p.xyz);
}

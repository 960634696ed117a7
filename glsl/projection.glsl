// projection.glsl - the orthographic projection of the image-space
// neighbour search (3.6.4: orthographic rather than perspective, so a pixel
// covers a thin cylinder and fewer particles collide in one pixel). The
// box is the cube around the bounding sphere of the particles, seen along
// u_view_dir; it contains every participating particle for any direction,
// so the direction may change from step to step (DEVIATIONS N-NEIGH-2).
uniform mat4 u_ortho;          // world -> clip, stored with the images
uniform vec2 u_image_size;     // resolution of the position image

vec4 sp_ortho_clip(vec3 p) { return u_ortho * vec4(p, 1.0); }

// The pixel centre (in [0,1]^2 texture coordinates) that p projects to.
vec2 sp_ortho_uv(vec3 p)
{
    vec4 c = sp_ortho_clip(p);
    vec2 px = floor((c.xy * 0.5 + 0.5) * u_image_size);
    return (px + 0.5) / u_image_size;
}

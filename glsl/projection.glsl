// projection.glsl - the orthographic projection of the image-space
// neighbour search (3.6.4: orthographic rather than perspective, so a pixel
// covers a thin cylinder and fewer particles collide in one pixel). The
// box is the cube around the bounding sphere of the particles, seen along
// u_view_dir; it contains every participating particle for any direction,
// so the direction may change from step to step (DEVIATIONS N-NEIGH-2).
uniform mat4 u_ortho;          // world -> clip, stored with the images
uniform vec2 u_image_size;     // resolution of the position image

vec4 sp_ortho_clip(vec3 p) { return u_ortho * vec4(p, 1.0); }

// The window position (pixels) that p projects to.
vec2 sp_ortho_window(vec3 p)
{
    vec4 c = sp_ortho_clip(p);
    return (c.xy * 0.5 + 0.5) * u_image_size;
}

// The pixel that pass 1 stored particle `index` at, as a texture coordinate,
// or vec2(-1) if another particle hides it. The rasteriser snaps a point to
// its subpixel grid (1/256 px on llvmpipe and most GPUs), so a particle
// within that of a pixel edge may land in the pixel across it: the 2 x 2
// pixels nearest the point are searched for the particle's own index.
vec2 sp_find_own_pixel(sampler2D image, vec3 p, float index)
{
    vec2 base = floor(sp_ortho_window(p) - 0.5);
    for (float k = 0.0; k < 4.0; k += 1.0) {
        // pixel k of the 2 x 2 block: (k mod 2, floor(k / 2)), in float (SM 3.0)
        vec2 uv = (base + vec2(mod(k, 2.0), floor(k * 0.5)) + 0.5) / u_image_size;
        if (texture(image, uv).w == index) return uv;
    }
    return vec2(-1.0);
}

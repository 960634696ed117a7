// positions.frag - pass 1: store the world position and the index of the
// particle; the depth test keeps the front-most one per pixel (3.6.4).
in vec4 v_particle;
out vec4 o_particle;
void main() { o_particle = v_particle; }

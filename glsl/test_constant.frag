// test_constant.frag - writes one uniform value to every texel (foundation
// test: RGBA32F readback must equal what was written, bit for bit).
uniform vec4 value;
out vec4 result;
void main() { result = value; }

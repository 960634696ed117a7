// test_broken.frag - fails to compile on purpose, in its included file, so
// the test can check that the error names the file and line.
#include "test_broken_lib.glsl"
out vec4 result;
void main() { result = vec4(broken()); }

// test_broken_lib.glsl - line 3 has the error.
float broken() {
    return undefined_symbol;
}

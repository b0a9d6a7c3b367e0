#version 460
// Visibility buffer (Burns & Hunt 2013): only the triangle id (+ depth). id = t + 1, so that
// 0 (the clear value) means "no geometry" and triangle 0 stays visible.
layout(location = 3) flat in uint v_triangle;
layout(location = 0) out uint o_id;
void main() {
    o_id = v_triangle + 1u;
}

// The shading pass as a ray-generation shader (for ray-tracing-pipeline techniques): one launch
// per pixel runs the same shade_pixel as the compute pass (shade_main.glsl, SHADE_RAYGEN 1).
void main() {
    shade_pixel(gl_LaunchIDEXT.xy);
}

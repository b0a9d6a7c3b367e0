// The reference: every light for every pixel.
vec3 gather_lights(Surface s, vec3 p, vec3 v, inout uvec4 cnt, uvec2 pix) {
    vec3 sum = vec3(0.0);
    uint count = frame.counts.y;
    for (uint i = 0; i < count; ++i) {
        if (light_inside(lights[i], p)) {
            cnt.w++;
            sum += light_eval(lights[i], s, p, v);
        }
    }
    cnt.z += count;
    return sum;
}

// Calibration: the G-buffer's four targets written by every pixel, after ITERS iterations of
// the ALU loop (0: pure fill).
#include "calibrate/alu_loop.glsl"
layout(location = 0) out vec4 o0;
layout(location = 1) out vec4 o1;
layout(location = 2) out vec4 o2;
layout(location = 3) out vec4 o3;
void main() {
    float v = ITERS > 0 ? alu_loop(gl_FragCoord.x * 1e-4, 1.0) : gl_FragCoord.x;
    o0 = vec4(v); o1 = vec4(0.5); o2 = vec4(0.25); o3 = vec4(gl_FragCoord.xy, 0.0, 1.0);
}

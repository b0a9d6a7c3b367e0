// Calibration: the ALU loop in a compute dispatch, one invocation per element.
#include "contract.glsl"  // CALIBRATE_ALU_WG
#include "calibrate/alu_loop.glsl"
layout(local_size_x = CALIBRATE_ALU_WG) in;
layout(set = 0, binding = 0) buffer Out { float v[]; } o;
void main() {
    uint i = gl_GlobalInvocationID.x;
    o.v[i] = alu_loop(float(i) * 1e-4, 1.0);
}

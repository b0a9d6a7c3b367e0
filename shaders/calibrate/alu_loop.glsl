// Fixed dependent ALU work that no project code touches (ITERS iterations, 8 FLOP each).
float alu_loop(float a, float b) {
    for (int k = 0; k < ITERS; ++k) {
        a = a * 0.99990 + b * 1e-3;
        b = b * 0.99995 - a * 1e-3;
    }
    return a + b;
}

// Opacity per unit length <-> extinction, and a segment's opacity: src/transfer.rs `extinction`,
// src/optics `segment_opacity` (the series branches keep small values exact in f32).
const float ALPHA_MAX = 1.0 - 1.0 / 1048576.0;
float extinction(float alpha) {
    float a = clamp(alpha, 0.0, ALPHA_MAX);
    if (a < 1.0 / 64.0) {
        return a * (1.0 + a * (0.5 + a * (1.0 / 3.0 + a * (0.25 + a * 0.2))));
    }
    return -log(1.0 - a);
}

float segment_opacity(float tau) {
    if (tau < 1.0 / 64.0) {
        return tau * (1.0 - tau * 0.5 * (1.0 - tau / 3.0 * (1.0 - tau * 0.25 * (1.0 - tau * 0.2))));
    }
    return 1.0 - exp(-tau);
}

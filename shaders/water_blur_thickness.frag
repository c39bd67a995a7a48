#version 330 core
// Water look: one direction of a separable Gaussian blur of the thickness (the sprites' sum is
// blotchy where spheres overlap unevenly). Pixels without water count as 0, so edges thin out.
uniform sampler2D thickness;
uniform ivec2 direction;   // (1, 0) or (0, 1)
uniform int blurRadius;    // [px]; sigma = blurRadius / 2

out float Thickness;

void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    ivec2 last = textureSize(thickness, 0) - 1;
    float inv2s2 = 2.0 / float(blurRadius * blurRadius);  // 1 / (2 sigma^2)
    float sum = 0.0, wsum = 0.0;
    for (int i = -blurRadius; i <= blurRadius; ++i) {
        float w = exp(-float(i * i) * inv2s2);
        sum += w * texelFetch(thickness, clamp(p + i * direction, ivec2(0), last), 0).r;
        wsum += w;
    }
    Thickness = sum / wsum;
}

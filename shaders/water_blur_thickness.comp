#version 430
// Water look: one direction of a separable Gaussian blur of the thickness (the sprites' sum is
// blotchy where spheres overlap unevenly), a pixel an invocation. Pixels without water count as 0,
// so edges thin out. RAW_SOURCE 1: the source is the thickness splat's fixed-point sums
// (water_splat.comp, THICKNESS_UNITS per metre); 0: the float image of the first direction.
#ifndef RAW_SOURCE
#define RAW_SOURCE 0
#endif
#ifndef THICKNESS_UNITS
#define THICKNESS_UNITS 1048576.0
#endif
#ifndef IMAGE_GROUP
#define IMAGE_GROUP 16
#endif
layout(local_size_x = IMAGE_GROUP, local_size_y = IMAGE_GROUP) in;  // render.IMAGE_GROUP

#if RAW_SOURCE
uniform usampler2D thickness;
float thicknessAt(ivec2 p) { return float(texelFetch(thickness, p, 0).r) / THICKNESS_UNITS; }
#else
uniform sampler2D thickness;
float thicknessAt(ivec2 p) { return texelFetch(thickness, p, 0).r; }
#endif
layout(r32f, binding = 0) uniform writeonly image2D blurred;
uniform ivec2 direction;   // (1, 0) or (0, 1)
uniform int blurRadius;    // [px]; sigma = blurRadius / 2

void main() {
    ivec2 p = ivec2(gl_GlobalInvocationID.xy);
    ivec2 last = textureSize(thickness, 0) - 1;
    if (any(greaterThan(p, last))) return;
    float inv2s2 = 2.0 / float(blurRadius * blurRadius);  // 1 / (2 sigma^2)
    float sum = 0.0, wsum = 0.0;
    for (int i = -blurRadius; i <= blurRadius; ++i) {
        float w = exp(-float(i * i) * inv2s2);
        sum += w * thicknessAt(clamp(p + i * direction, ivec2(0), last));
        wsum += w;
    }
    imageStore(blurred, p, vec4(sum / wsum));
}

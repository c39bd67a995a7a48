#version 430
// Water look, pass "smoothing": one direction of the depth filter, run x then y per iteration
// (a compute shader, a pixel an invocation: water_splat.comp says why compute).
// Separable on purpose: a radius of R pixels costs 2(2R+1) taps instead of (2R+1)^2 (R reaches
// 20-30 px at 1080p), and the narrow-range filter's range extension needs the samples in order of
// distance from the centre, which a line gives. Iterating the pair removes the cross artefacts.
//
// Gaussian weights with sigma = R / 3, R = the filter's world radius projected at this pixel's
// depth (capped at MAX_RADIUS_PX). Eye depth 0 = no water: such a pixel stays 0.
// NARROW_RANGE 1 (Truong & Yuksel 2018, "A Narrow-Range Filter for Screen-Space Fluid Rendering"):
//   a sample nearer than the range [d - threshold, d + threshold] (another surface in front) is left
//   out, and so is the mirrored sample on the other side, keeping the filter symmetric; a sample
//   beyond it (water behind, or no water) counts as d + clampDepth, so silhouettes round off
//   instead of being pulled back; a sample inside widens the range around itself (range extension).
// NARROW_RANGE 0: bilateral; range weight exp(-(d_s - d)^2 / (2 depthSigma^2)), no-water samples out.
#ifndef NARROW_RANGE
#define NARROW_RANGE 1
#endif
#ifndef MAX_RADIUS_PX
#define MAX_RADIUS_PX 32
#endif
// RAW_SOURCE 1: the source is the depth splat's image (the float bits of the eye depth,
// 0xffffffff where no sphere is); 0: a float image of an earlier filter pass.
#ifndef RAW_SOURCE
#define RAW_SOURCE 0
#endif
#ifndef IMAGE_GROUP
#define IMAGE_GROUP 16
#endif
layout(local_size_x = IMAGE_GROUP, local_size_y = IMAGE_GROUP) in;  // render.IMAGE_GROUP

#if RAW_SOURCE
uniform usampler2D depth;
float eyeDepth(ivec2 p) {
    uint bits = texelFetch(depth, p, 0).r;
    return bits == 0xffffffffu ? 0.0 : uintBitsToFloat(bits);
}
#else
uniform sampler2D depth;
float eyeDepth(ivec2 p) { return texelFetch(depth, p, 0).r; }
#endif
layout(r32f, binding = 0) uniform writeonly image2D filtered;
uniform ivec2 direction;        // (1, 0) or (0, 1)
uniform float radiusPxPerDepth; // world radius projected: pixels at eye depth 1 m
uniform float threshold;        // narrow range [m]
uniform float clampDepth;       // narrow range [m]
uniform float depthSigma;       // bilateral [m]

#if NARROW_RANGE
// One sample of one side: its depth and weight, the side's range updated (range extension).
void narrowRange(inout float s, inout float w, inout float lower, inout float upper, float d) {
    if (s > 0.0 && s < lower) {
        w = 0.0;   // in front of the range: another surface
    } else if (s <= 0.0 || s > upper) {
        s = d + clampDepth;   // behind the range or no water
    } else {
        lower = min(lower, s - threshold);
        upper = max(upper, s + threshold);
    }
}
#endif

void main() {
    ivec2 p = ivec2(gl_GlobalInvocationID.xy);
    ivec2 last = textureSize(depth, 0) - 1;
    if (any(greaterThan(p, last))) return;
    float d = eyeDepth(p);
    if (d <= 0.0) {
        imageStore(filtered, p, vec4(0.0));
        return;
    }
    int radius = int(min(ceil(radiusPxPerDepth / d), float(MAX_RADIUS_PX)));
    float sigma = max(float(radius) / 3.0, 0.5);
    float inv2s2 = 1.0 / (2.0 * sigma * sigma);
    float sum = d, wsum = 1.0;
#if NARROW_RANGE
    float lowerA = d - threshold, upperA = d + threshold, lowerB = lowerA, upperB = upperA;
#endif
    for (int i = 1; i <= radius; ++i) {
        float g = exp(-float(i * i) * inv2s2);
        float a = eyeDepth(clamp(p + i * direction, ivec2(0), last));
        float b = eyeDepth(clamp(p - i * direction, ivec2(0), last));
#if NARROW_RANGE
        float wa = g, wb = g;
        narrowRange(a, wa, lowerA, upperA, d);
        narrowRange(b, wb, lowerB, upperB, d);
        float w = min(wa, wb);   // both sides or neither: symmetric
        sum += w * (a + b);
        wsum += 2.0 * w;
#else
        float wa = a > 0.0 ? g * exp(-(a - d) * (a - d) / (2.0 * depthSigma * depthSigma)) : 0.0;
        float wb = b > 0.0 ? g * exp(-(b - d) * (b - d) / (2.0 * depthSigma * depthSigma)) : 0.0;
        sum += wa * a + wb * b;
        wsum += wa + wb;
#endif
    }
    imageStore(filtered, p, vec4(sum / wsum));
}

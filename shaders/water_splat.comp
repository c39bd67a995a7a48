#version 430
// Water look, passes "depth" and "thickness": the particles' spheres splatted into an image by a
// compute shader, one invocation per particle, which visits the pixels of its sphere's disc on
// screen. Compute, not point sprites: a compute dispatch runs on all of a GPU's SMs, where its
// graphics pipeline (vertex and fragment shaders) may run on only a few of them
// (bench/NOTES.md, "Rendering: the water look's passes").
//
// The sprite of particles.vert, pixel for pixel: the disc of diameter s = radius P[1][1] H / depth
// (at least 1 px) around the projected centre; the pixel whose centre is at (u, v) on it (u^2 + v^2
// <= 1, in disc radii, v up) sees the sphere's point ViewCenter + radius (u, v, sqrt(1 - u^2 - v^2))
// (view space). A point counts where its window depth lies in [0, scene depth): in front of what the
// background pass drew (SCENE_DEPTH 1: its depth texture, texel (SCALE x + SCALE - 1, SCALE y +
// SCALE - 1) for this image's pixel (x, y)), behind the near plane and before the far one.
//  DEPTH 1: the nearest point's eye depth (-view z, > 0) per pixel: atomic min of its float bits
//           (ordered as the floats are, for positive floats) into an image cleared to 0xffffffff.
//  DEPTH 0: the sum of the spheres' chords along the view ray, 2 radius sqrt(1 - u^2 - v^2), times
//           volumeRatio (particle volume / sphere volume, so that the sum estimates the path length
//           through the water), in fixed point (THICKNESS_UNITS per metre): integer sums do not
//           depend on the order the invocations run in.
#ifndef DEPTH
#define DEPTH 1
#endif
#ifndef SCENE_DEPTH
#define SCENE_DEPTH 0
#endif
#ifndef SCALE
#define SCALE 1
#endif
#ifndef THICKNESS_UNITS
#define THICKNESS_UNITS 1048576.0
#endif
#ifndef SPLAT_GROUP
#define SPLAT_GROUP 128
#endif
layout(local_size_x = SPLAT_GROUP) in;  // render.SPLAT_GROUP

layout(std430, binding = 0) readonly buffer Positions { float position[]; };  // x, y, z per particle
layout(r32ui, binding = 0) uniform uimage2D target;
#if SCENE_DEPTH
uniform sampler2D sceneDepth;
#endif
uniform mat4 view;
uniform mat4 projection;
uniform float radius;       // sphere radius [m]
uniform uint count;         // particles
uniform float volumeRatio;  // DEPTH 0

void main() {
    // a dispatch of more groups than one dimension allows spans rows of groups (gl_NumWorkGroups.y)
    uint i = gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * gl_WorkGroupSize.x;
    if (i >= count) return;
    vec3 c = (view * vec4(position[3 * i], position[3 * i + 1], position[3 * i + 2], 1.0)).xyz;
    if (!(-c.z > 1e-6)) return;  // at or behind the eye: no disc (and every point of it nearer than the near plane)
    ivec2 size = imageSize(target);
    vec4 clip = projection * vec4(c, 1.0);
    vec2 centre = (clip.xy / clip.w * 0.5 + 0.5) * vec2(size);
    float s = max(1.0, radius * projection[1][1] * float(size.y) / -c.z);
    // pixels whose centres lie in the sprite's square [centre - s/2, centre + s/2), on the image
    ivec2 lo = max(ivec2(ceil(centre - 0.5 * s - 0.5)), ivec2(0));
    ivec2 hi = min(ivec2(ceil(centre + 0.5 * s - 0.5)), size);
    for (int y = lo.y; y < hi.y; ++y) {
        for (int x = lo.x; x < hi.x; ++x) {
            vec2 uv = 2.0 * (vec2(x, y) + 0.5 - centre) / s;
            float r2 = dot(uv, uv);
            if (r2 > 1.0) continue;
            float h = sqrt(1.0 - r2);
            float z = c.z + radius * h;
            float depth = 0.5 * (projection[2][2] * z + projection[3][2]) / -z + 0.5;
#if SCENE_DEPTH
            float limit = texelFetch(sceneDepth, ivec2(x, y) * SCALE + (SCALE - 1), 0).r;
#else
            float limit = 1.0;
#endif
            if (!(depth >= 0.0 && depth < limit)) continue;
            ivec2 p = ivec2(x, y);
#if DEPTH
            uint bits = floatBitsToUint(-z);
            if (bits < imageLoad(target, p).r) imageAtomicMin(target, p, bits);  // the load skips most atomics
#else
            imageAtomicAdd(target, p, uint(2.0 * radius * h * volumeRatio * THICKNESS_UNITS + 0.5));
#endif
        }
    }
}

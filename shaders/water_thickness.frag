#version 330 core
#extension GL_ARB_conservative_depth : enable
// Water look, pass "thickness" (half resolution, additive): each sphere adds the length of its
// chord along the view ray [m], scaled by particle volume / sphere volume so that the sum over
// overlapping spheres estimates the path length through the water (the expected chord sum per unit
// path is number density * sphere volume). Spheres hidden behind the scene's geometry add nothing.
//
// SCENE_DEPTH 1 (the background pass left depth: obstacles, ...): a fragment whose sphere depth is
// at or behind the scene's is dropped by the ordinary depth test ("<", no depth writes) against a
// half-resolution copy of the scene's depth (water_scene_depth.frag, SCALE 2: the texel this pass's
// pixel (x, y) used to fetch, (2x + 1, 2y + 1)); gl_FragDepth is the fragment's sphere depth, declared
// depth_greater (particles.vert rasterises the sprite at its sphere's nearest point), so that sprites
// wholly behind the geometry are rejected before shading. SCENE_DEPTH 0: the scene's depth is the
// cleared 1 everywhere, and only fragments beyond the far plane (depth >= 1) are dropped; no
// texture is read.
#ifndef SCENE_DEPTH
#define SCENE_DEPTH 1
#endif
#if SCENE_DEPTH && defined(GL_ARB_conservative_depth)
layout(depth_greater) out float gl_FragDepth;
#endif
in vec3 ViewCenter;

uniform mat4 projection;
uniform float radius;
uniform float volumeRatio;     // particle volume (mass / rest density) / (4/3 pi radius^3)

out float Thickness;

void main() {
    vec2 uv = gl_PointCoord * 2.0 - 1.0;
    uv.y = -uv.y;
    float r2 = dot(uv, uv);
    if (r2 > 1.0) discard;
    float h = sqrt(1.0 - r2);
    // the window depth of the sphere's point: only its view z counts (a perspective projection's
    // clip z and w do not depend on view x and y)
    float z = ViewCenter.z + radius * h;
    float depth = 0.5 * (gl_DepthRange.diff * (projection[2][2] * z + projection[3][2]) / -z
                         + gl_DepthRange.near + gl_DepthRange.far);
#if SCENE_DEPTH
    gl_FragDepth = max(depth, gl_FragCoord.z);
#else
    if (depth >= 1.0) discard;
#endif
    Thickness = 2.0 * radius * h * volumeRatio;
}

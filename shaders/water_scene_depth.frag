#version 330 core
// Water look: the background pass's window depth copied into another depth buffer (a full-screen
// triangle, depth test "always"), for the ordinary depth test to drop fragments behind the scene's
// geometry. SCALE 1: same size, texel (x, y) to pixel (x, y). SCALE 2: the half-resolution
// thickness pass's, pixel (x, y) from texel (2x + 1, 2y + 1) (clamped), the one the thickness pass
// used to fetch per fragment.
#ifndef SCALE
#define SCALE 1.0
#endif
uniform sampler2D sceneDepth;

void main() {
    ivec2 p = min(ivec2(gl_FragCoord.xy * SCALE), textureSize(sceneDepth, 0) - 1);
    gl_FragDepth = texelFetch(sceneDepth, p, 0).r;
}

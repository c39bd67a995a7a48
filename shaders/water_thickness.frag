#version 330 core
// Water look, pass "thickness" (half resolution, additive): each sphere adds the length of its
// chord along the view ray [m], scaled by particle volume / sphere volume so that the sum over
// overlapping spheres estimates the path length through the water (the expected chord sum per unit
// path is number density * sphere volume). Spheres hidden behind the scene's geometry add nothing.
in vec3 ViewCenter;

uniform mat4 projection;
uniform float radius;
uniform float volumeRatio;     // particle volume (mass / rest density) / (4/3 pi radius^3)
uniform sampler2D sceneDepth;  // full resolution: this pass's pixel (x, y) covers (2x, 2y)

out float Thickness;

void main() {
    vec2 uv = gl_PointCoord * 2.0 - 1.0;
    uv.y = -uv.y;
    float r2 = dot(uv, uv);
    if (r2 > 1.0) discard;
    float h = sqrt(1.0 - r2);
    vec4 clip = projection * vec4(ViewCenter + radius * vec3(uv, h), 1.0);
    float depth = 0.5 * (gl_DepthRange.diff * clip.z / clip.w + gl_DepthRange.near + gl_DepthRange.far);
    ivec2 full = min(ivec2(gl_FragCoord.xy * 2.0), textureSize(sceneDepth, 0) - 1);
    if (depth >= texelFetch(sceneDepth, full, 0).r) discard;
    Thickness = 2.0 * radius * h * volumeRatio;
}

#version 330 core
// Water look, pass "depth": each sphere's eye-space depth (distance along the view axis, > 0),
// nearest sphere per pixel (depth-tested on the exact per-fragment sphere depth, not the sprite's).
// 0 stays where there is no water. Fragments behind the scene's own geometry (obstacles; depth in
// sceneDepth, drawn before) are dropped, so the water's surface is only where it is seen.
in vec3 ViewCenter;

uniform mat4 projection;
uniform float radius;
uniform sampler2D sceneDepth;  // window depth of the background pass, same size as this pass

out float EyeDepth;

void main() {
    vec2 uv = gl_PointCoord * 2.0 - 1.0;
    uv.y = -uv.y;   // gl_PointCoord's y runs down
    float r2 = dot(uv, uv);
    if (r2 > 1.0) discard;
    vec3 surface = ViewCenter + radius * vec3(uv, sqrt(1.0 - r2));
    vec4 clip = projection * vec4(surface, 1.0);
    float depth = 0.5 * (gl_DepthRange.diff * clip.z / clip.w + gl_DepthRange.near + gl_DepthRange.far);
    if (depth >= texelFetch(sceneDepth, ivec2(gl_FragCoord.xy), 0).r) discard;
    gl_FragDepth = depth;
    EyeDepth = -surface.z;
}

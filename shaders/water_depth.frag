#version 330 core
#extension GL_ARB_conservative_depth : enable
// Water look, pass "depth": each sphere's eye-space depth (distance along the view axis, > 0),
// nearest sphere per pixel (depth-tested on the exact per-fragment sphere depth, not the sprite's).
// 0 stays where there is no water. Fragments behind the scene's own geometry (obstacles, and what
// else the background pass left depth of) are dropped, so the water's surface is only where it is
// seen: the depth buffer starts as a copy of the background pass's depth (water_scene_depth.frag),
// and the ordinary depth test does both. With conservative depth (particles.vert rasterises each
// sprite at its sphere's nearest point; gl_FragDepth is declared depth_greater) the GPU can reject a
// sprite's fragments before shading them, against the spheres in front and against the scene alike.
#ifdef GL_ARB_conservative_depth
layout(depth_greater) out float gl_FragDepth;
#endif
in vec3 ViewCenter;

uniform mat4 projection;
uniform float radius;

out float EyeDepth;

void main() {
    vec2 uv = gl_PointCoord * 2.0 - 1.0;
    uv.y = -uv.y;   // gl_PointCoord's y runs down
    float r2 = dot(uv, uv);
    if (r2 > 1.0) discard;
    vec3 surface = ViewCenter + radius * vec3(uv, sqrt(1.0 - r2));
    vec4 clip = projection * vec4(surface, 1.0);
    float depth = 0.5 * (gl_DepthRange.diff * clip.z / clip.w + gl_DepthRange.near + gl_DepthRange.far);
    // max: the depth_greater promise also where rounding (or the near plane's clamp) would break it
    gl_FragDepth = max(depth, gl_FragCoord.z);
    EyeDepth = -surface.z;
}

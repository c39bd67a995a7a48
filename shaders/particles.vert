#version 330 core
// Particles as point sprites: one vertex per particle, sized to cover its sphere on screen.
//
// Conservative depth (early depth test): a point sprite is rasterised at one depth, its vertex's,
// and the fragment shaders overwrite it with the exact per-fragment sphere depth (gl_FragDepth,
// declared depth_greater). That depth is of the view-space point ViewCenter + radius * (u, v, h),
// h = sqrt(1 - u^2 - v^2) in [0, 1], so it is never nearer than view z = ViewCenter.z + radius (the
// sphere's nearest point; window depth grows with the distance along the view axis). The vertex's
// depth is put there, with x, y and w unchanged (the sprite lands on the same pixels at the same
// size), so that the rasterised depth is <= every fragment's written depth and the GPU may reject a
// sprite's fragments against the depth buffer before shading them. A vertex the original clip test
// keeps (centre within the near and far planes) stays inside (the moved depth is clamped to the near
// plane); one it drops stays dropped.
in vec3 in_position;   // world position [m]
in float in_foam;      // foam factor in [0, 1] (sphcore.render.foam_factor)

uniform mat4 view;
uniform mat4 projection;
uniform float radius;           // sphere radius [m]
uniform float viewport_height;  // [px]

out vec3 WorldPos;    // sphere centre, world space
out vec3 ViewCenter;  // sphere centre, view space
out float Foam;

void main() {
    vec4 v = view * vec4(in_position, 1.0);
    WorldPos = in_position;
    ViewCenter = v.xyz;
    Foam = clamp(in_foam, 0.0, 1.0);
    vec4 clip = projection * v;
    if (clip.w > 0.0 && abs(clip.z) <= clip.w) {
        float zNear = v.z + radius;   // the sphere's nearest point (view space, the eye looks down -z)
        float ndcNear = zNear < 0.0 ? (projection[2][2] * zNear + projection[3][2]) / -zNear : -1.0;
        clip.z = clamp(max(min(ndcNear, clip.z / clip.w), -1.0) * clip.w, -clip.w, clip.w);
    }
    gl_Position = clip;
    // Projected diameter of the sphere: 2 r * (H / 2) * projection[1][1] / depth.
    gl_PointSize = max(1.0, radius * projection[1][1] * viewport_height / max(-v.z, 1e-6));
}

#version 330 core
// Particles as point sprites: one vertex per particle, sized to cover its sphere on screen.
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
    gl_Position = projection * v;
    // Projected diameter of the sphere: 2 r * (H / 2) * projection[1][1] / depth.
    gl_PointSize = max(1.0, radius * projection[1][1] * viewport_height / max(-v.z, 1e-6));
}

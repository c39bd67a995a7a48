#version 330 core
// Diffuse particles (foam; drawn only when the scene has it): one quad per particle, instanced,
// stretched on screen along the particle's motion over `stretch_time` so that fast spray reads as
// streaks, and at least `width` pixels long and wide.
in vec2 in_corner;     // (-1..1, -1..1): along the motion, across it
in vec3 in_position;   // world position [m]
in vec3 in_velocity;   // [m/s]
in float in_kind;      // 0 spray, 1 foam, 2 bubble

uniform mat4 view;
uniform mat4 projection;
uniform vec2 viewport;        // [px]
uniform float width;          // [px]
uniform float stretch_time;   // [s]
uniform vec3 kindBrightness;  // spray, foam, bubble

out vec2 Corner;
out float Brightness;

void main() {
    vec4 a = projection * view * vec4(in_position, 1.0);
    vec4 b = projection * view * vec4(in_position - in_velocity * stretch_time, 1.0);
    vec2 sa = a.xy / max(a.w, 1e-6) * 0.5 * viewport, sb = b.xy / max(b.w, 1e-6) * 0.5 * viewport;
    vec2 along = sa - sb;
    float len = length(along);
    vec2 dir = len > 1e-3 ? along / len : vec2(1.0, 0.0);
    vec2 across = vec2(-dir.y, dir.x);
    float half_len = max(0.5 * len, 0.5 * width);
    // centred between now and the trail's start; half the width across
    vec2 centre = 0.5 * (sa + sb);
    vec2 pixel = centre + dir * (in_corner.x * half_len) + across * (in_corner.y * 0.5 * width);
    gl_Position = vec4(pixel / (0.5 * viewport) * a.w, a.z, a.w);
    Corner = in_corner;
    int kind = int(in_kind + 0.5);
    Brightness = kind == 0 ? kindBrightness.x : (kind == 1 ? kindBrightness.y : kindBrightness.z);
}

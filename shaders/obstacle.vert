#version 330 core
// Triangles in world space: the scene's solid obstacles (drawn only when it has some), and the
// water look's glass tank (tank.frag).
in vec3 in_position;
in vec3 in_normal;
uniform mat4 view;
uniform mat4 projection;
out vec3 WorldPos;
out vec3 Normal;
void main() {
    WorldPos = in_position;
    Normal = in_normal;
    gl_Position = projection * view * vec4(in_position, 1.0);
}

#version 330 core
// Triangles in world space: the water look's glass tank (tank.frag) and the stage's floor
// (floor.frag). (The obstacles, which may move: body.vert.)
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

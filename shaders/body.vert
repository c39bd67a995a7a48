#version 330 core
// The scene's solid obstacles (drawn only when it has some): each body's triangles as the scene
// places them at rest, moved by its pose now (model: a rigid motion, so its rotation turns the
// normals too; the identity for a body at rest).
in vec3 in_position;
in vec3 in_normal;
uniform mat4 model;
uniform mat4 view;
uniform mat4 projection;
out vec3 WorldPos;
out vec3 Normal;
void main() {
    vec4 world = model * vec4(in_position, 1.0);
    WorldPos = world.xyz;
    Normal = mat3(model) * in_normal;
    gl_Position = projection * view * world;
}

#version 330 core
// The frame, top row first, for Renderer.read(): OpenGL stores rows bottom-up and an image top-down.
// Turning the rows over here, a trivial pass on the GPU, saves the host a copy of the whole frame
// (bench/NOTES.md, "Rendering: the water look's passes").
uniform sampler2D frame;
out vec4 colour;
void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    colour = texelFetch(frame, ivec2(p.x, textureSize(frame, 0).y - 1 - p.y), 0);
}

#version 330 core
// The frame, top row first, for Renderer.read(): OpenGL stores rows bottom-up and an image top-down.
// Turning the rows over here (a few microseconds at 1080p on a GPU) saves the host a copy of the
// frame (0.7 ms at 1920x1080, measured on an H100's host: bench/NOTES.md).
uniform sampler2D frame;
out vec4 colour;
void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    colour = texelFetch(frame, ivec2(p.x, textureSize(frame, 0).y - 1 - p.y), 0);
}

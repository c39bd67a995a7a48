#version 430
// Water look: an image of the splat passes (water_splat.comp) set to `value` before they add to it.
layout(local_size_x = 16, local_size_y = 16) in;
layout(r32ui, binding = 0) uniform writeonly uimage2D target;
uniform uint value;

void main() {
    ivec2 p = ivec2(gl_GlobalInvocationID.xy);
    if (all(lessThan(p, imageSize(target)))) imageStore(target, p, uvec4(value));
}

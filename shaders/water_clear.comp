#version 430
// Water look: an image of the splat passes (water_splat.comp) set to `value` before they add to it.
#ifndef IMAGE_GROUP
#define IMAGE_GROUP 16
#endif
layout(local_size_x = IMAGE_GROUP, local_size_y = IMAGE_GROUP) in;  // render.IMAGE_GROUP
layout(r32ui, binding = 0) uniform writeonly uimage2D target;
uniform uint value;

void main() {
    ivec2 p = ivec2(gl_GlobalInvocationID.xy);
    if (all(lessThan(p, imageSize(target)))) imageStore(target, p, uvec4(value));
}

#version 330 core
// The environment behind everything: the cubemap sampled along each pixel's view ray.
in vec2 ndc;
uniform mat4 invProjection;
uniform mat4 invView;
uniform samplerCube skybox;
out vec4 FragColor;
void main() {
    vec4 p = invProjection * vec4(ndc, 1.0, 1.0);
    vec3 dirWorld = (invView * vec4(p.xyz / p.w, 0.0)).xyz;
    FragColor = vec4(texture(skybox, normalize(dirWorld)).rgb, 1.0);
}

#version 330 core
#extension GL_ARB_conservative_depth : enable
// Sphere impostors with the starting point's look: Blinn-Phong-style lighting (ambient 0.5,
// diffuse 0.6, specular 0.2, shininess 32), cubemap reflection and refraction (eta = 1/1.33)
// mixed by Schlick's Fresnel (F0 = 0.04) raised to 0.3, refraction tinted by the water colour,
// foam mixing to white by foam^1.5 with alpha mix(baseAlpha, 1, foam).
// ENVIRONMENT_LIGHT (defined by the renderer, from the scene's environment_reflections): 0 leaves the
// cubemap terms out of the program, lighting only.
#ifndef ENVIRONMENT_LIGHT
#define ENVIRONMENT_LIGHT 1
#endif
#ifdef GL_ARB_conservative_depth
// never nearer than the sprite's rasterised depth (particles.vert): early depth tests stay on
layout(depth_greater) out float gl_FragDepth;
#endif
in vec3 WorldPos;
in vec3 ViewCenter;
in float Foam;

uniform mat4 projection;
uniform mat4 invView;
uniform float radius;
uniform vec3 lightPos;
uniform vec3 lightColor;
uniform vec3 viewPos;
uniform vec3 waterColor;
uniform float baseAlpha;   // 0.2 in the starting point
#if ENVIRONMENT_LIGHT
uniform float envWeight;   // share of the environment term in the final colour
uniform samplerCube skybox;
#endif

out vec4 FragColor;

void main() {
    // gl_PointCoord runs from the sprite's upper-left corner: flip y so that +y is up in view space.
    vec2 uv = gl_PointCoord * 2.0 - 1.0;
    uv.y = -uv.y;
    float r2 = dot(uv, uv);
    if (r2 > 1.0) {
        discard;   // outside the disc: a round particle
    }
    vec3 normalView = vec3(uv, sqrt(1.0 - r2));
    vec3 normalWorld = normalize((invView * vec4(normalView, 0.0)).xyz);

    // Per-fragment depth of the sphere's surface (not of the flat sprite).
    vec4 clip = projection * vec4(ViewCenter + radius * normalView, 1.0);
    float ndcDepth = clip.z / clip.w;
    // max: the depth_greater promise also where rounding (or the near plane's clamp) would break it
    gl_FragDepth = max(0.5 * (gl_DepthRange.diff * ndcDepth + gl_DepthRange.near + gl_DepthRange.far),
                       gl_FragCoord.z);

    vec3 fragPosWorld = WorldPos + normalWorld * radius;
    vec3 viewDir = normalize(viewPos - fragPosWorld);
    vec3 lightDir = normalize(lightPos - fragPosWorld);

    // --- Lighting ---
    vec3 ambient = 0.5 * lightColor * waterColor;
    float diff = max(dot(normalWorld, lightDir), 0.0);
    vec3 diffuse = 0.6 * diff * lightColor * waterColor;
    vec3 reflectDir = reflect(-lightDir, normalWorld);
    float spec = pow(max(dot(viewDir, reflectDir), 0.0), 32.0);
    vec3 specular = 0.2 * spec * lightColor;

#if ENVIRONMENT_LIGHT
    // --- Environment reflection and refraction ---
    vec3 I = normalize(fragPosWorld - viewPos);
    vec3 reflectColor = texture(skybox, reflect(I, normalWorld)).rgb;
    vec3 refractColor = texture(skybox, refract(I, normalWorld, 1.0 / 1.33)).rgb;
    refractColor *= waterColor;   // absorption
    float cosTheta = max(dot(normalWorld, -I), 0.0);
    float fresnel = 0.04 + (1.0 - 0.04) * pow(1.0 - cosTheta, 5.0);
    vec3 envColor = mix(refractColor, reflectColor, pow(fresnel, 0.3));

    vec3 finalColor = mix(ambient + diffuse, envColor, envWeight) + specular;
#else
    vec3 finalColor = ambient + diffuse + specular;
#endif

    // --- Foam ---
    finalColor = mix(finalColor, vec3(1.0), pow(Foam, 1.5));
    float alpha = mix(baseAlpha, 1.0, Foam);
    FragColor = vec4(min(finalColor, vec3(1.0)), alpha);
}

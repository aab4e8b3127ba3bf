// A depth-camera cloud drawn as a surface mesh over its image grid (software rasterisers; see
// render/depth_mesh.rs): vertices at grid nodes every few pixels, each pixel's colour from the
// image as a texture (sRGB, so the sample is linear), sampled nearest so no colour is blurred.

// `FrameUniforms` and `frame` (group 0, binding 0) come from frame.wgsl, prepended by the renderer.

@group(1) @binding(0) var color_texture: texture_2d<f32>;
@group(1) @binding(1) var color_sampler: sampler;

struct MeshVertex {
    @location(0) position: vec3<f32>, // world position (m)
    @location(1) uv: vec2<f32>,       // the node's pixel centre in the image, 0..1
};

struct VertexOut {
    @builtin(position) position: vec4<f32>,
    @location(0) uv: vec2<f32>,
};

@vertex
fn vs_main(v: MeshVertex) -> VertexOut {
    var out: VertexOut;
    out.position = frame.clip_from_world * vec4<f32>(v.position, 1.0);
    out.uv = v.uv;
    return out;
}

@fragment
fn fs_main(in: VertexOut) -> @location(0) vec4<f32> {
    return vec4<f32>(textureSampleLevel(color_texture, color_sampler, in.uv, 0.0).rgb, 1.0);
}

// Draws the offscreen 3D view (linear colour) into egui's render pass as a full-viewport triangle.

@group(0) @binding(0) var view_color: texture_2d<f32>;
@group(0) @binding(1) var view_sampler: sampler;

struct VertexOut {
    @builtin(position) position: vec4<f32>,
    @location(0) texcoord: vec2<f32>,
};

@vertex
fn vs_main(@builtin(vertex_index) vertex_index: u32) -> VertexOut {
    // One triangle covering the viewport: (-1,-1) (3,-1) (-1,3).
    let uv = vec2<f32>(f32((vertex_index << 1u) & 2u), f32(vertex_index & 2u));
    var out: VertexOut;
    out.position = vec4<f32>(uv * 2.0 - 1.0, 0.0, 1.0);
    out.texcoord = vec2<f32>(uv.x, 1.0 - uv.y);
    return out;
}

fn srgb_from_linear(linear: vec3<f32>) -> vec3<f32> {
    let cutoff = linear < vec3<f32>(0.0031308);
    let lower = linear * vec3<f32>(12.92);
    let higher = vec3<f32>(1.055) * pow(linear, vec3<f32>(1.0 / 2.4)) - vec3<f32>(0.055);
    return select(higher, lower, cutoff);
}

/// For a linear (sRGB-encoding) framebuffer.
@fragment
fn fs_main_linear_framebuffer(in: VertexOut) -> @location(0) vec4<f32> {
    let color = textureSample(view_color, view_sampler, in.texcoord);
    return vec4<f32>(color.rgb, 1.0);
}

/// For a gamma-space framebuffer (egui's preferred Rgba8Unorm / Bgra8Unorm).
@fragment
fn fs_main_gamma_framebuffer(in: VertexOut) -> @location(0) vec4<f32> {
    let color = textureSample(view_color, view_sampler, in.texcoord);
    return vec4<f32>(srgb_from_linear(color.rgb), 1.0);
}

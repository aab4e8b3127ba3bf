// The per-frame uniforms every 3D shader reads (`render::FrameUniforms` on the Rust side).
// WGSL has no include: the renderers prepend this file to point_cloud, lines and mesh
// (`render::shader`), and tests/shaders.rs validates the composed sources.

struct FrameUniforms {
    clip_from_world: mat4x4<f32>,
    camera_right_world: vec4<f32>,
    camera_down_world: vec4<f32>,
    light_dir_world: vec4<f32>,
    viewport_size_px: vec2<f32>,
    focal_length_px: f32,
    near_plane_m: f32,
    pixels_per_point: f32,
    point_min_radius_px: f32,
    point_radius_scale: f32,
    _padding: f32,
};

@group(0) @binding(0) var<uniform> frame: FrameUniforms;

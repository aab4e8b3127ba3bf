// Coloured point cloud: one camera-facing quad (6 vertices) per instance.
// Instance data comes from a vertex buffer (no storage buffers: WebGL2-compatible).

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
    _padding: vec2<f32>,
};

@group(0) @binding(0) var<uniform> frame: FrameUniforms;

struct PointInstance {
    @location(0) position_radius: vec4<f32>, // xyz world position (m), w radius (m)
    @location(1) color: vec4<f32>,           // sRGB-encoded unorm colour
};

struct VertexOut {
    @builtin(position) position: vec4<f32>,
    @location(0) color_linear: vec3<f32>,
    @location(1) corner: vec2<f32>,
};

fn linear_from_srgb(srgb: vec3<f32>) -> vec3<f32> {
    let cutoff = srgb < vec3<f32>(0.04045);
    let lower = srgb / vec3<f32>(12.92);
    let higher = pow((srgb + vec3<f32>(0.055)) / vec3<f32>(1.055), vec3<f32>(2.4));
    return select(higher, lower, cutoff);
}

fn quad_corner(vertex_index: u32) -> vec2<f32> {
    // Two triangles: (0,1,2) (2,1,3) over corners (-1,-1) (1,-1) (-1,1) (1,1).
    var corners = array<vec2<f32>, 6>(
        vec2<f32>(-1.0, -1.0),
        vec2<f32>(1.0, -1.0),
        vec2<f32>(-1.0, 1.0),
        vec2<f32>(-1.0, 1.0),
        vec2<f32>(1.0, -1.0),
        vec2<f32>(1.0, 1.0),
    );
    return corners[vertex_index % 6u];
}

@vertex
fn vs_main(@builtin(vertex_index) vertex_index: u32, instance: PointInstance) -> VertexOut {
    var out: VertexOut;
    let corner = quad_corner(vertex_index);
    let center_clip = frame.clip_from_world * vec4<f32>(instance.position_radius.xyz, 1.0);
    out.corner = corner;
    out.color_linear = linear_from_srgb(instance.color.rgb);
    if center_clip.w < frame.near_plane_m {
        // Behind the camera: emit a degenerate triangle outside the clip volume.
        out.position = vec4<f32>(2.0, 2.0, 2.0, 1.0);
        return out;
    }
    let radius_px = max(instance.position_radius.w * frame.focal_length_px / center_clip.w, frame.point_min_radius_px);
    let offset_ndc = corner * radius_px * 2.0 / frame.viewport_size_px;
    out.position = vec4<f32>(center_clip.xy + offset_ndc * center_clip.w, center_clip.z, center_clip.w);
    return out;
}

@fragment
fn fs_main(in: VertexOut) -> @location(0) vec4<f32> {
    if dot(in.corner, in.corner) > 1.0 {
        discard;
    }
    return vec4<f32>(in.color_linear, 1.0);
}

// Coloured point cloud: one camera-facing triangle (3 vertices) per instance, enclosing the
// point's disc; the fragment shader cuts the disc out. Instance data comes from a vertex
// buffer (no storage buffers: WebGL2-compatible). Colours arrive already linear (unorm16).

// `FrameUniforms` and `frame` (group 0, binding 0) come from frame.wgsl, prepended by the renderer.

struct PointInstance {
    @location(0) position_radius: vec4<f32>, // xyz world position (m), w radius (m)
    @location(1) color_linear: vec4<f32>,    // linear unorm16 colour
};

struct VertexOut {
    @builtin(position) position: vec4<f32>,
    @location(0) color_linear: vec3<f32>,
    @location(1) corner: vec2<f32>,
};

fn triangle_corner(vertex_index: u32) -> vec2<f32> {
    // An equilateral triangle whose incircle is the unit disc: (-√3, -1), (√3, -1), (0, 2).
    // Arithmetic instead of a lookup table: dynamic array indexing is slow on software rasterisers.
    let i = vertex_index % 3u;
    let x = 1.7320508 * (f32(i == 1u) - f32(i == 0u));
    let y = select(-1.0, 2.0, i == 2u);
    return vec2<f32>(x, y);
}

@vertex
fn vs_main(@builtin(vertex_index) vertex_index: u32, instance: PointInstance) -> VertexOut {
    var out: VertexOut;
    let corner = triangle_corner(vertex_index);
    let center_clip = frame.clip_from_world * vec4<f32>(instance.position_radius.xyz, 1.0);
    out.corner = corner;
    out.color_linear = instance.color_linear.rgb;
    if center_clip.w < frame.near_plane_m {
        // Behind the camera: emit a degenerate triangle outside the clip volume.
        out.position = vec4<f32>(2.0, 2.0, 2.0, 1.0);
        return out;
    }
    // The level-of-detail scale applies after the minimum so subsampled clouds stay closed.
    let radius_px = max(instance.position_radius.w * frame.focal_length_px / center_clip.w, frame.point_min_radius_px)
        * frame.point_radius_scale;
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

// Far-away clouds (discs of at most about a pixel): one point primitive per point, from the
// same instance buffer bound with per-vertex stepping.
struct PixelOut {
    @builtin(position) position: vec4<f32>,
    @location(0) color_linear: vec3<f32>,
};

@vertex
fn vs_pixel(point: PointInstance) -> PixelOut {
    var out: PixelOut;
    out.position = frame.clip_from_world * vec4<f32>(point.position_radius.xyz, 1.0);
    out.color_linear = point.color_linear.rgb;
    return out;
}

@fragment
fn fs_pixel(in: PixelOut) -> @location(0) vec4<f32> {
    return vec4<f32>(in.color_linear, 1.0);
}

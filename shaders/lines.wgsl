// Thick line segments: one screen-space quad (6 vertices) per segment instance.
// Segments are clipped against the near plane in clip space; ends get square caps
// of half the width so consecutive segments of a strip join without gaps.

// `FrameUniforms` and `frame` (group 0, binding 0) come from frame.wgsl, prepended by the renderer.

struct SegmentInstance {
    @location(0) start_world: vec3<f32>,
    @location(1) end_world: vec3<f32>,
    @location(2) color: vec4<f32>,     // sRGB-encoded unorm colour
    @location(3) width_points: f32,    // UI points (logical pixels)
};

struct VertexOut {
    @builtin(position) position: vec4<f32>,
    @location(0) color_linear: vec3<f32>,
};

fn linear_from_srgb(srgb: vec3<f32>) -> vec3<f32> {
    let cutoff = srgb < vec3<f32>(0.04045);
    let lower = srgb / vec3<f32>(12.92);
    let higher = pow((srgb + vec3<f32>(0.055)) / vec3<f32>(1.055), vec3<f32>(2.4));
    return select(higher, lower, cutoff);
}

@vertex
fn vs_main(@builtin(vertex_index) vertex_index: u32, segment: SegmentInstance) -> VertexOut {
    var out: VertexOut;
    out.color_linear = linear_from_srgb(segment.color.rgb);

    var start_clip = frame.clip_from_world * vec4<f32>(segment.start_world, 1.0);
    var end_clip = frame.clip_from_world * vec4<f32>(segment.end_world, 1.0);
    let near = frame.near_plane_m;
    if start_clip.w < near && end_clip.w < near {
        out.position = vec4<f32>(2.0, 2.0, 2.0, 1.0);
        return out;
    }
    // Clip-space coordinates are linear along the segment, so clip at w = near there.
    if start_clip.w < near {
        let t = (near - start_clip.w) / (end_clip.w - start_clip.w);
        start_clip = mix(start_clip, end_clip, t);
    } else if end_clip.w < near {
        let t = (near - end_clip.w) / (start_clip.w - end_clip.w);
        end_clip = mix(end_clip, start_clip, t);
    }

    let half_viewport = frame.viewport_size_px * 0.5;
    let start_px = start_clip.xy / start_clip.w * half_viewport;
    let end_px = end_clip.xy / end_clip.w * half_viewport;
    let delta_px = end_px - start_px;
    let length_px = length(delta_px);
    var dir = vec2<f32>(1.0, 0.0);
    if length_px > 1e-6 {
        dir = delta_px / length_px;
    }
    let normal = vec2<f32>(-dir.y, dir.x);
    let half_width_px = 0.5 * max(segment.width_points * frame.pixels_per_point, 1.0);

    // Quad corners: (end?, side) for two triangles.
    var is_end = array<f32, 6>(0.0, 0.0, 1.0, 1.0, 0.0, 1.0);
    var side = array<f32, 6>(-1.0, 1.0, -1.0, -1.0, 1.0, 1.0);
    let i = vertex_index % 6u;
    let at_end = is_end[i] > 0.5;
    let base_clip = select(start_clip, end_clip, at_end);
    let base_px = select(start_px, end_px, at_end);
    let cap = select(-half_width_px, half_width_px, at_end);
    let corner_px = base_px + normal * side[i] * half_width_px + dir * cap;
    out.position = vec4<f32>(corner_px / half_viewport * base_clip.w, base_clip.z, base_clip.w);
    return out;
}

@fragment
fn fs_main(in: VertexOut) -> @location(0) vec4<f32> {
    return vec4<f32>(in.color_linear, 1.0);
}

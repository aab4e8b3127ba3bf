// Instanced unit meshes (box, cylinder) with two-sided Lambert shading.

// `FrameUniforms` and `frame` (group 0, binding 0) come from frame.wgsl, prepended by the renderer.

struct MeshVertex {
    @location(0) position_model: vec3<f32>,
    @location(1) normal_model: vec3<f32>,
};

struct MeshInstance {
    @location(2) world_from_model_0: vec4<f32>,
    @location(3) world_from_model_1: vec4<f32>,
    @location(4) world_from_model_2: vec4<f32>,
    @location(5) world_from_model_3: vec4<f32>,
    @location(6) color: vec4<f32>, // sRGB-encoded unorm colour
};

struct VertexOut {
    @builtin(position) position: vec4<f32>,
    @location(0) normal_world: vec3<f32>,
    @location(1) color_linear: vec3<f32>,
};

fn linear_from_srgb(srgb: vec3<f32>) -> vec3<f32> {
    let cutoff = srgb < vec3<f32>(0.04045);
    let lower = srgb / vec3<f32>(12.92);
    let higher = pow((srgb + vec3<f32>(0.055)) / vec3<f32>(1.055), vec3<f32>(2.4));
    return select(higher, lower, cutoff);
}

@vertex
fn vs_main(vertex: MeshVertex, instance: MeshInstance) -> VertexOut {
    var out: VertexOut;
    let world_from_model = mat4x4<f32>(
        instance.world_from_model_0,
        instance.world_from_model_1,
        instance.world_from_model_2,
        instance.world_from_model_3,
    );
    let position_world = world_from_model * vec4<f32>(vertex.position_model, 1.0);
    out.position = frame.clip_from_world * position_world;
    // Cofactor matrix = inverse transpose up to scale: correct normals under non-uniform scale.
    let c0 = instance.world_from_model_0.xyz;
    let c1 = instance.world_from_model_1.xyz;
    let c2 = instance.world_from_model_2.xyz;
    let n = vertex.normal_model;
    out.normal_world = n.x * cross(c1, c2) + n.y * cross(c2, c0) + n.z * cross(c0, c1);
    out.color_linear = linear_from_srgb(instance.color.rgb);
    return out;
}

@fragment
fn fs_main(in: VertexOut, @builtin(front_facing) front_facing: bool) -> @location(0) vec4<f32> {
    var normal = normalize(in.normal_world);
    if !front_facing {
        normal = -normal;
    }
    let lambert = max(dot(normal, frame.light_dir_world.xyz), 0.0);
    let shade = 0.3 + 0.7 * lambert;
    return vec4<f32>(in.color_linear * shade, 1.0);
}

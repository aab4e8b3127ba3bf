//! Coloured point clouds drawn as instanced camera-facing discs.
//!
//! Instance data lives in a vertex buffer uploaded once per cloud version (WebGL2 has no
//! storage buffers in vertex shaders); each instance is expanded to one 3-vertex triangle
//! around its disc. Colours are converted to linear on upload (unorm16) so the vertex shader,
//! does no colour maths.
//!
//! Level of detail: instances are uploaded in a shuffled order, so drawing the first `k` of
//! them is a uniform subsample (drawn with radii scaled by `sqrt(n / k)` to keep the surface
//! closed). Software rasterisers (lavapipe/llvmpipe) pay ~0.3-0.5 µs per visible point, so the
//! renderer caps the points drawn there (see [`super::ViewRenderer`]). Clouds whose discs
//! would be at most one pixel wide are drawn as one-pixel point primitives instead.

use wgpu::util::DeviceExt as _;

use lilac_core::geometry::PointCloud;

use super::depth_stencil_state;
use super::target::VIEW_COLOR_FORMAT;

/// Default world radius of a point per metre of depth (about half a VGA pixel's footprint at
/// `fx ≈ 500`, slightly enlarged so neighbouring points close the surface).
pub const DEFAULT_RADIUS_PER_DEPTH: f32 = 1.4e-3;

/// One point on the GPU: position and radius (metres), linear colour (unorm16).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct PointInstance {
    pub position_radius: [f32; 4],
    pub color_linear: [u16; 4],
}

impl PointInstance {
    const ATTRIBUTES: [wgpu::VertexAttribute; 2] = wgpu::vertex_attr_array![0 => Float32x4, 1 => Unorm16x4];

    fn layout(step_mode: wgpu::VertexStepMode) -> wgpu::VertexBufferLayout<'static> {
        wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<Self>() as wgpu::BufferAddress,
            step_mode,
            attributes: &Self::ATTRIBUTES,
        }
    }
}

/// sRGB u8 → linear unorm16 lookup table.
fn linear_u16_from_srgb_table() -> [u16; 256] {
    let mut table = [0u16; 256];
    for (i, entry) in table.iter_mut().enumerate() {
        let c = i as f64 / 255.0;
        let linear = if c <= 0.04045 { c / 12.92 } else { ((c + 0.055) / 1.055).powf(2.4) };
        *entry = (linear * 65535.0).round() as u16;
    }
    table
}

/// Builds GPU instances for `cloud`: radius `radius_per_depth * |z|` (at least 1 mm); points
/// with non-finite coordinates are skipped.
pub fn build_point_instances(cloud: &PointCloud, radius_per_depth: f32) -> Vec<PointInstance> {
    let lut = linear_u16_from_srgb_table();
    cloud
        .positions_in_camera
        .iter()
        .zip(cloud.colors.iter().chain(std::iter::repeat(&[200, 200, 200])))
        .filter(|(p, _)| p.iter().all(|v| v.is_finite()))
        .map(|(p, c)| PointInstance {
            position_radius: [p[0], p[1], p[2], (p[2].abs() * radius_per_depth).max(1e-3)],
            color_linear: [lut[c[0] as usize], lut[c[1] as usize], lut[c[2] as usize], u16::MAX],
        })
        .collect()
}

/// Median distance between consecutive points divided by their depth (the angular spacing of
/// a cloud unprojected from a depth image in row order); an overestimate for unordered clouds,
/// which errs towards drawing discs.
pub fn estimate_spacing_per_depth(instances: &[PointInstance]) -> f32 {
    if instances.len() < 2 {
        return f32::INFINITY;
    }
    let step = (instances.len() / 4096).max(1);
    let mut ratios: Vec<f32> = (0..instances.len() - 1)
        .step_by(step)
        .map(|i| {
            let (a, b) = (instances[i].position_radius, instances[i + 1].position_radius);
            let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
            d / a[2].abs().max(1e-3)
        })
        .filter(|r| r.is_finite())
        .collect();
    if ratios.is_empty() {
        return f32::INFINITY;
    }
    ratios.sort_by(f32::total_cmp);
    ratios[ratios.len() / 2]
}

/// Shuffles instances in place (Fisher-Yates, fixed seed) so any prefix is a uniform subsample.
pub fn shuffle_for_level_of_detail(instances: &mut [PointInstance]) {
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = move || {
        // SplitMix64.
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    };
    for i in (1..instances.len()).rev() {
        let j = (next() % (i as u64 + 1)) as usize;
        instances.swap(i, j);
    }
}

/// A point cloud uploaded to the GPU (in level-of-detail order).
pub struct GpuPointCloud {
    pub instances: wgpu::Buffer,
    pub count: u32,
    /// Mean position (metres) and typical neighbour spacing per metre of depth, for choosing
    /// how to draw it.
    pub centroid: [f32; 3],
    pub spacing_per_depth: f32,
}

impl GpuPointCloud {
    /// Uploads instances (already shuffled; `spacing_per_depth` from [`estimate_spacing_per_depth`]
    /// before shuffling). An empty cloud gets a dummy buffer and draws nothing.
    pub fn upload(device: &wgpu::Device, instances: &[PointInstance], spacing_per_depth: f32) -> Self {
        let dummy = [<PointInstance as bytemuck::Zeroable>::zeroed()];
        let contents: &[PointInstance] = if instances.is_empty() { &dummy } else { instances };
        let buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("point_cloud_instances"),
            contents: bytemuck::cast_slice(contents),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let mut centroid = [0.0f64; 3];
        for instance in instances {
            for (c, p) in centroid.iter_mut().zip(instance.position_radius) {
                *c += p as f64;
            }
        }
        let n = instances.len().max(1) as f64;
        Self {
            instances: buffer,
            count: instances.len() as u32,
            centroid: centroid.map(|c| (c / n) as f32),
            spacing_per_depth,
        }
    }
}

/// How a cloud is drawn this frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointDraw {
    /// Points drawn (a prefix of the shuffled instances).
    pub count: u32,
    /// Screen-radius multiplier compensating for the subsampling (`sqrt(total / count)`).
    pub radius_scale: f32,
    /// One-pixel point primitives instead of discs.
    pub as_pixels: bool,
}

impl PointDraw {
    /// Chooses how to draw `cloud` with at most `budget` points, seen from `eye` with a
    /// focal length of `focal_length_px`.
    pub fn choose(cloud: &GpuPointCloud, budget: usize, eye: [f32; 3], focal_length_px: f32) -> Self {
        let count = cloud.count.min(budget.clamp(1, u32::MAX as usize) as u32);
        let radius_scale = if count == 0 { 1.0 } else { (cloud.count as f32 / count as f32).sqrt() };
        let d = [cloud.centroid[0] - eye[0], cloud.centroid[1] - eye[1], cloud.centroid[2] - eye[2]];
        let distance_m = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt().max(1e-3);
        // Neighbours (of the drawn subsample) under a pixel apart on screen: one-pixel points
        // leave no holes and cost a fraction of discs on software rasterisers.
        let spacing_m = cloud.spacing_per_depth * cloud.centroid[2].abs() * radius_scale;
        let spacing_px = spacing_m * focal_length_px / distance_m;
        Self { count, radius_scale, as_pixels: spacing_px <= 0.9 }
    }
}

/// Pipeline drawing [`GpuPointCloud`]s into a view target.
pub struct PointCloudRenderer {
    discs: wgpu::RenderPipeline,
    pixels: wgpu::RenderPipeline,
}

impl PointCloudRenderer {
    pub fn new(device: &wgpu::Device, frame_layout: &wgpu::BindGroupLayout) -> Self {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("point_cloud.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("../../../shaders/point_cloud.wgsl").into()),
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("point_cloud"),
            bind_group_layouts: &[Some(frame_layout)],
            immediate_size: 0,
        });
        let create = |label: &str, vertex: &str, fragment: &str, step_mode, topology| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some(vertex),
                    compilation_options: Default::default(),
                    buffers: &[Some(PointInstance::layout(step_mode))],
                },
                primitive: wgpu::PrimitiveState { topology, ..Default::default() },
                depth_stencil: Some(depth_stencil_state()),
                multisample: wgpu::MultisampleState::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some(fragment),
                    compilation_options: Default::default(),
                    targets: &[Some(VIEW_COLOR_FORMAT.into())],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let discs = create(
            "point_cloud_discs",
            "vs_main",
            "fs_main",
            wgpu::VertexStepMode::Instance,
            wgpu::PrimitiveTopology::TriangleList,
        );
        let pixels = create(
            "point_cloud_pixels",
            "vs_pixel",
            "fs_pixel",
            wgpu::VertexStepMode::Vertex,
            wgpu::PrimitiveTopology::PointList,
        );
        Self { discs, pixels }
    }

    /// Records the draw of `cloud` as chosen by `how` (its radius scale must already be in the
    /// frame uniforms, bound at group 0).
    pub fn draw(&self, pass: &mut wgpu::RenderPass<'_>, cloud: &GpuPointCloud, how: PointDraw) {
        let count = how.count.min(cloud.count);
        if count == 0 {
            return;
        }
        pass.set_vertex_buffer(0, cloud.instances.slice(..));
        if how.as_pixels {
            pass.set_pipeline(&self.pixels);
            pass.draw(0..count, 0..1);
        } else {
            pass.set_pipeline(&self.discs);
            pass.draw(0..3, 0..count);
        }
    }
}

// Keep the GPU layout in sync with point_cloud.wgsl.
const _: () = assert!(std::mem::size_of::<PointInstance>() == 24);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn instances_skip_non_finite_points_and_scale_radius_with_depth() {
        let cloud = PointCloud {
            positions_in_camera: vec![[0.0, 0.0, 2.0], [f32::NAN, 0.0, 1.0], [0.1, 0.2, 0.5]],
            colors: vec![[10, 20, 30], [1, 2, 3], [40, 50, 60]],
        };
        let instances = build_point_instances(&cloud, 0.01);
        assert_eq!(instances.len(), 2);
        // sRGB 20 ≈ linear 0.00699.
        assert_eq!(instances[0].color_linear[3], u16::MAX);
        assert!((instances[0].color_linear[1] as f32 / 65535.0 - 0.00699).abs() < 1e-4);
        assert!((instances[0].position_radius[3] - 0.02).abs() < 1e-6);
        assert!((instances[1].position_radius[3] - 0.005).abs() < 1e-6);
    }

    #[test]
    fn shuffle_is_a_deterministic_permutation() {
        let cloud = PointCloud {
            positions_in_camera: (0..1000).map(|i| [i as f32, 0.0, 1.0]).collect(),
            colors: vec![[0, 0, 0]; 1000],
        };
        let mut a = build_point_instances(&cloud, 0.01);
        let mut b = a.clone();
        shuffle_for_level_of_detail(&mut a);
        shuffle_for_level_of_detail(&mut b);
        assert_eq!(a, b);
        let mut xs: Vec<u32> = a.iter().map(|i| i.position_radius[0] as u32).collect();
        assert_ne!(xs[..10], [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]);
        // A prefix covers the whole range roughly uniformly.
        let prefix_mean = xs[..100].iter().sum::<u32>() as f32 / 100.0;
        assert!((prefix_mean - 500.0).abs() < 100.0, "{prefix_mean}");
        xs.sort_unstable();
        assert_eq!(xs, (0..1000).collect::<Vec<_>>());
    }
}

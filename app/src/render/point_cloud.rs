//! Coloured point clouds drawn as instanced camera-facing discs.
//!
//! Instance data lives in a vertex buffer uploaded once per cloud version (WebGL2 has no
//! storage buffers in vertex shaders); each instance is expanded to one 3-vertex triangle
//! around its disc. On software rasterisers the discs can come from an *expanded* buffer instead
//! ([`DiscGeometry::Expanded`]): every point written three times and drawn as a plain triangle
//! list, without instancing. Same shader, same pixels; three times the memory. WebGL2 on
//! SwiftShader (a browser without a GPU) pays several times more for an instanced draw than for
//! the same triangles drawn plainly. Colours are converted to linear on upload (unorm16) so the vertex shader,
//! does no colour maths.
//!
//! Level of detail: instances are uploaded in nested random groups (1/32 of the points, another
//! 1/32, 1/16, 1/8, 1/4, 1/2), each group in the original order, which keeps the spatial locality
//! software rasterisers need (a full shuffle made them 2x slower). A prefix ending at a group
//! boundary is a uniform random subsample (a plain stride would alias with the image rows of a
//! depth-image cloud), drawn with radii scaled by `sqrt(n / k)` to keep the surface closed. Software rasterisers (lavapipe/llvmpipe) pay ~0.3-0.5 µs per visible point, so the
//! renderer caps the points drawn there (see [`super::ViewRenderer`]), and draws a cloud unprojected
//! from a depth image as a surface mesh instead (`super::depth_mesh`). Clouds whose discs
//! would be at most one pixel wide are drawn as one-pixel point primitives instead.

use wgpu::util::DeviceExt as _;

use lilac_core::geometry::PointCloud;

use super::target::VIEW_COLOR_FORMAT;
use super::{depth_stencil_state, linear_from_srgb};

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
    const ATTRIBUTES: [wgpu::VertexAttribute; 2] =
        wgpu::vertex_attr_array![0 => Float32x4, 1 => Unorm16x4];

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
        *entry = (linear_from_srgb(i as u8) * 65535.0).round() as u16;
    }
    table
}

/// Builds GPU instances for `cloud`: radius `radius_per_depth * |z|` (at least 1 mm); points
/// with non-finite coordinates are skipped.
pub fn build_point_instances(cloud: &PointCloud, radius_per_depth: f32) -> Vec<PointInstance> {
    let colors = cloud
        .colors
        .iter()
        .chain(std::iter::repeat(&crate::theme::UNCOLOURED_POINT));
    instances_of(
        cloud.positions_in_camera.iter().zip(colors),
        radius_per_depth,
    )
}

/// [`build_point_instances`] of the points of `cloud` at `indices` only (indices past the cloud
/// are skipped).
pub fn build_point_instances_at(
    cloud: &PointCloud,
    indices: &[u32],
    radius_per_depth: f32,
) -> Vec<PointInstance> {
    let points = indices.iter().filter_map(|&i| {
        let p = cloud.positions_in_camera.get(i as usize)?;
        let c = cloud
            .colors
            .get(i as usize)
            .unwrap_or(&crate::theme::UNCOLOURED_POINT);
        Some((p, c))
    });
    instances_of(points, radius_per_depth)
}

fn instances_of<'a>(
    points: impl Iterator<Item = (&'a [f32; 3], &'a [u8; 3])>,
    radius_per_depth: f32,
) -> Vec<PointInstance> {
    let lut = linear_u16_from_srgb_table();
    points
        .filter(|(p, _)| p.iter().all(|v| v.is_finite()))
        .map(|(p, c)| PointInstance {
            position_radius: [p[0], p[1], p[2], (p[2].abs() * radius_per_depth).max(1e-3)],
            color_linear: [
                lut[c[0] as usize],
                lut[c[1] as usize],
                lut[c[2] as usize],
                u16::MAX,
            ],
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
            let (a, b) = (
                instances[i].position_radius,
                instances[i + 1].position_radius,
            );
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

/// A well-mixed 64-bit hash (SplitMix64 finaliser).
fn split_mix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The coarsest level-of-detail group holds about `1 / LOD_COARSEST_STRIDE` of the points (a power of two).
pub const LOD_COARSEST_STRIDE: usize = 32;

/// Reorders instances into level-of-detail groups (group `g` holds about a `2^g / 32` share,
/// chosen by a fixed hash of the index; each group keeps the original order). Returns the
/// reordered instances and the cumulative group ends (ascending, the last is the total): the
/// prefix up to `ends[k]` is a random subsample of about `n / (LOD_COARSEST_STRIDE >> k)` points.
pub fn order_for_level_of_detail(instances: &[PointInstance]) -> (Vec<PointInstance>, Vec<u32>) {
    let levels = LOD_COARSEST_STRIDE.trailing_zeros();
    let group_of = |i: usize| levels - (split_mix64(i as u64).trailing_zeros().min(levels)); // 0 = coarsest
    let mut ordered = Vec::with_capacity(instances.len());
    let mut ends = Vec::with_capacity(levels as usize + 1);
    for group in 0..=levels {
        ordered.extend(
            instances
                .iter()
                .enumerate()
                .filter(|(i, _)| group_of(*i) == group)
                .map(|(_, p)| *p),
        );
        ends.push(ordered.len() as u32);
    }
    (ordered, ends)
}

/// How many instances fit one vertex buffer on a device with `limits` (`max_buffer_size`, and the
/// `u32` instance count of a draw call).
pub fn instance_budget(limits: &wgpu::Limits) -> usize {
    let size = std::mem::size_of::<PointInstance>() as u64;
    (limits.max_buffer_size / size).min(u32::MAX as u64) as usize
}

/// Keeps the first `budget` instances of a level-of-detail ordering (a uniform subsample, since each
/// prefix of the ordering is one) and clamps the group ends to it. Returns how many were dropped.
pub fn fit_to_budget(ordered: &mut Vec<PointInstance>, ends: &mut [u32], budget: usize) -> usize {
    let dropped = ordered.len().saturating_sub(budget);
    ordered.truncate(budget);
    for e in ends.iter_mut() {
        *e = (*e).min(budget as u32);
    }
    dropped
}

/// How discs reach the rasteriser.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum DiscGeometry {
    /// One instance per point, three vertices each (GPUs).
    #[default]
    Instanced,
    /// Each point written three times into a vertex buffer, drawn as a triangle list.
    Expanded,
}

impl DiscGeometry {
    /// Expanded on CPU adapters (lavapipe, SwiftShader), instanced on GPUs.
    pub fn for_adapter(adapter: &wgpu::AdapterInfo) -> Self {
        if adapter.device_type == wgpu::DeviceType::Cpu {
            Self::Expanded
        } else {
            Self::Instanced
        }
    }
}

/// `instances` with each written three times (one per corner of its triangle), in order, so that
/// the first `3 k` vertices are the first `k` points.
pub fn expand_for_triangle_list(instances: &[PointInstance]) -> Vec<PointInstance> {
    instances.iter().flat_map(|p| [*p; 3]).collect()
}

/// A point cloud uploaded to the GPU (in level-of-detail order).
pub struct GpuPointCloud {
    pub instances: wgpu::Buffer,
    /// The same points three times each ([`DiscGeometry::Expanded`]), when uploaded so.
    pub expanded: Option<wgpu::Buffer>,
    pub count: u32,
    /// Mean position (metres) and typical neighbour spacing per metre of depth, for choosing
    /// how to draw it.
    pub centroid: [f32; 3],
    pub spacing_per_depth: f32,
    /// Cumulative ends of the level-of-detail groups (see [`order_for_level_of_detail`]).
    pub lod_ends: Vec<u32>,
    /// CPU copy of the coarsest group's positions, for per-frame visibility estimates.
    pub lod_sample: Vec<[f32; 3]>,
    /// Points left out because the cloud exceeded the device's buffer limit (0 normally).
    pub dropped: usize,
    /// The cloud as a depth mesh (software rasterisers, clouds with a pixel grid; see
    /// `depth_mesh`), set after the upload.
    pub mesh: Option<super::depth_mesh::GpuDepthMesh>,
}

impl GpuPointCloud {
    /// Orders `instances` for level of detail and uploads them (also expanded, for
    /// [`DiscGeometry::Expanded`]). An empty cloud gets a dummy buffer and draws nothing.
    pub fn upload(
        device: &wgpu::Device,
        instances: &[PointInstance],
        geometry: DiscGeometry,
    ) -> Self {
        let spacing_per_depth = estimate_spacing_per_depth(instances);
        let (mut instances, mut lod_ends) = order_for_level_of_detail(instances);
        // Past the device's buffer limit wgpu panics; keep a uniform subsample that fits.
        let dropped = fit_to_budget(
            &mut instances,
            &mut lod_ends,
            instance_budget(&device.limits()),
        );
        if dropped > 0 {
            log::warn!(
                "point cloud: {dropped} of {} points left out to fit the GPU's {} byte buffer limit",
                instances.len() + dropped,
                device.limits().max_buffer_size
            );
        }
        let instances = instances.as_slice();
        let dummy = [<PointInstance as bytemuck::Zeroable>::zeroed()];
        let contents: &[PointInstance] = if instances.is_empty() {
            &dummy
        } else {
            instances
        };
        let buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("point_cloud_instances"),
            contents: bytemuck::cast_slice(contents),
            usage: wgpu::BufferUsages::VERTEX,
        });
        // Three times the instances must also fit the buffer limit; past it, draw instanced.
        let expanded_bytes = 3 * std::mem::size_of_val(contents) as u64;
        let expanded = (geometry == DiscGeometry::Expanded
            && expanded_bytes <= device.limits().max_buffer_size)
            .then(|| {
                device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("point_cloud_expanded"),
                    contents: bytemuck::cast_slice(&expand_for_triangle_list(contents)),
                    usage: wgpu::BufferUsages::VERTEX,
                })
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
            expanded,
            count: instances.len() as u32,
            centroid: centroid.map(|c| (c / n) as f32),
            spacing_per_depth,
            lod_sample: instances
                .iter()
                .take(lod_ends.first().copied().unwrap_or(0) as usize)
                .map(|p| {
                    [
                        p.position_radius[0],
                        p.position_radius[1],
                        p.position_radius[2],
                    ]
                })
                .collect(),
            lod_ends,
            dropped,
            mesh: None,
        }
    }
}

/// How a cloud is drawn this frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointDraw {
    /// Points drawn (a prefix of the level-of-detail ordered instances).
    pub count: u32,
    /// Screen-radius multiplier compensating for the subsampling (`sqrt(total / count)`).
    pub radius_scale: f32,
    /// One-pixel point primitives instead of discs.
    pub as_pixels: bool,
    /// The depth-mesh level drawn instead of the discs (an index into
    /// [`GpuPointCloud::mesh`]'s levels; its edge points as discs).
    pub mesh_level: Option<usize>,
}

/// Extra radius factor for subsampled clouds: a random subsample leaves Poisson gaps that
/// `sqrt(n / k)` alone does not close.
const SUBSAMPLE_RADIUS_FACTOR: f32 = 1.3;

impl PointDraw {
    /// Chooses how to draw `cloud` with at most `budget` visible points through `clip_from_world`
    /// (a viewport with focal length `focal_length_px`). Visibility and on-screen spacing are
    /// estimated from the cloud's coarsest level-of-detail group, projected on the CPU.
    pub fn choose(
        cloud: &GpuPointCloud,
        budget: usize,
        clip_from_world: &nalgebra::Matrix4<f32>,
        focal_length_px: f32,
    ) -> Self {
        // depth-in-source-camera / depth-in-view of visible sample points. Plain arithmetic on
        // the matrix rows: this runs every frame over thousands of points, in debug builds too.
        let row = |r: usize| -> [f32; 4] { std::array::from_fn(|c| clip_from_world[(r, c)]) };
        let (row_x, row_y, row_w) = (row(0), row(1), row(3));
        let dot = |m: &[f32; 4], p: &[f32; 3]| m[0] * p[0] + m[1] * p[1] + m[2] * p[2] + m[3];
        let mut depth_ratios: Vec<f32> = cloud
            .lod_sample
            .iter()
            .filter_map(|p| {
                let w = dot(&row_w, p);
                let visible = w > super::OrbitCamera::NEAR_PLANE_M
                    && dot(&row_x, p).abs() <= w
                    && dot(&row_y, p).abs() <= w;
                visible.then(|| p[2].abs() / w)
            })
            .collect();
        let visible_fraction = if cloud.lod_sample.is_empty() {
            1.0
        } else {
            (depth_ratios.len() as f32 / cloud.lod_sample.len() as f32)
                .max(1.0 / cloud.lod_sample.len() as f32)
        };
        // The finest level whose visible part fits the budget (at least the coarsest level).
        let budget_total = (budget as f64 / visible_fraction as f64).min(u32::MAX as f64) as u32;
        // A depth mesh (software rasterisers): its finest level within the budget, else its
        // coarsest; every point is drawn, as mesh or edge point, so no radius scale.
        if let Some(mesh) = cloud.mesh.as_ref().filter(|m| !m.levels.is_empty()) {
            let level = mesh
                .levels
                .iter()
                .position(|l| l.primitives() <= budget_total)
                .unwrap_or(mesh.levels.len() - 1);
            return Self {
                count: mesh.levels[level].edge_count,
                radius_scale: 1.0,
                as_pixels: false,
                mesh_level: Some(level),
            };
        }
        let count = if cloud.count <= budget_total {
            cloud.count
        } else {
            cloud
                .lod_ends
                .iter()
                .copied()
                .filter(|&end| end <= budget_total)
                .max()
                .or_else(|| cloud.lod_ends.first().copied())
                .unwrap_or(cloud.count)
        };
        let subsample_scale = if count == 0 {
            1.0
        } else {
            (cloud.count as f32 / count as f32).sqrt()
        };
        let radius_scale = if count < cloud.count {
            subsample_scale * SUBSAMPLE_RADIUS_FACTOR
        } else {
            1.0
        };
        // One-pixel points when (nearly) all visible neighbours are under a pixel apart: no
        // holes, and a fraction of the cost of discs on software rasterisers.
        let near_ratio = if depth_ratios.is_empty() {
            f32::INFINITY
        } else {
            let k = depth_ratios.len() * 98 / 100;
            *depth_ratios.select_nth_unstable_by(k, f32::total_cmp).1
        };
        let spacing_px = cloud.spacing_per_depth * subsample_scale * near_ratio * focal_length_px;
        Self {
            count,
            radius_scale,
            as_pixels: count == cloud.count && spacing_px <= 1.0,
            mesh_level: None,
        }
    }
}

/// Pipeline drawing [`GpuPointCloud`]s into a view target.
pub struct PointCloudRenderer {
    discs: wgpu::RenderPipeline,
    discs_expanded: wgpu::RenderPipeline,
    pixels: wgpu::RenderPipeline,
}

impl PointCloudRenderer {
    pub fn new(device: &wgpu::Device, frame_layout: &wgpu::BindGroupLayout) -> Self {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("point_cloud.wgsl"),
            source: wgpu::ShaderSource::Wgsl(super::shader::POINT_CLOUD.into()),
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
                primitive: wgpu::PrimitiveState {
                    topology,
                    ..Default::default()
                },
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
        // The same vertex shader: `vertex_index % 3` is still the corner.
        let discs_expanded = create(
            "point_cloud_discs_expanded",
            "vs_main",
            "fs_main",
            wgpu::VertexStepMode::Vertex,
            wgpu::PrimitiveTopology::TriangleList,
        );
        let pixels = create(
            "point_cloud_pixels",
            "vs_pixel",
            "fs_pixel",
            wgpu::VertexStepMode::Vertex,
            wgpu::PrimitiveTopology::PointList,
        );
        Self {
            discs,
            discs_expanded,
            pixels,
        }
    }

    /// Records the draw of `cloud` as chosen by `how` (its radius scale must already be in the
    /// frame uniforms, bound at group 0).
    pub fn draw(&self, pass: &mut wgpu::RenderPass<'_>, cloud: &GpuPointCloud, how: PointDraw) {
        if let (Some(level), Some(mesh)) = (how.mesh_level, &cloud.mesh) {
            // The mesh itself is drawn by the depth-mesh pipeline; here its edge points.
            if let Some((buffer, count)) = mesh.edge_points(level) {
                pass.set_vertex_buffer(0, buffer.slice(..));
                pass.set_pipeline(&self.discs_expanded);
                pass.draw(0..3 * count, 0..1);
            }
            return;
        }
        let count = how.count.min(cloud.count);
        if count == 0 {
            return;
        }
        match (&cloud.expanded, how.as_pixels) {
            (_, true) => {
                pass.set_vertex_buffer(0, cloud.instances.slice(..));
                pass.set_pipeline(&self.pixels);
                pass.draw(0..count, 0..1);
            }
            (Some(expanded), false) => {
                pass.set_vertex_buffer(0, expanded.slice(..));
                pass.set_pipeline(&self.discs_expanded);
                pass.draw(0..3 * count, 0..1);
            }
            (None, false) => {
                pass.set_vertex_buffer(0, cloud.instances.slice(..));
                pass.set_pipeline(&self.discs);
                pass.draw(0..3, 0..count);
            }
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
            pixels: None,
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
    fn level_of_detail_groups_are_nested_uniform_subsamples_in_order() {
        let n = 100_000;
        let cloud = PointCloud {
            positions_in_camera: (0..n).map(|i| [i as f32, 0.0, 1.0]).collect(),
            colors: vec![[0, 0, 0]; n],
            pixels: None,
        };
        let (ordered, ends) = order_for_level_of_detail(&build_point_instances(&cloud, 0.01));
        assert_eq!(ends.len(), 6);
        assert_eq!(*ends.last().unwrap() as usize, n);
        let xs: Vec<u32> = ordered
            .iter()
            .map(|i| i.position_radius[0] as u32)
            .collect();
        let mut all = xs.clone();
        all.sort_unstable();
        assert_eq!(all, (0..n as u32).collect::<Vec<_>>(), "a permutation");
        let mut start = 0;
        for (k, &end) in ends.iter().enumerate() {
            let expected = n as f64 / (LOD_COARSEST_STRIDE >> k) as f64;
            assert!(
                (end as f64 - expected).abs() < 0.1 * expected,
                "level {k}: {end} vs {expected}"
            );
            let group = &xs[start..end as usize];
            assert!(
                group.windows(2).all(|w| w[0] < w[1]),
                "group {k} keeps the original order"
            );
            // Spread over the whole cloud, not clustered.
            let mean = group.iter().map(|&x| x as f64).sum::<f64>() / group.len() as f64;
            assert!(
                (mean - n as f64 / 2.0).abs() < 0.05 * n as f64,
                "group {k} mean {mean}"
            );
            start = end as usize;
        }
    }

    #[test]
    fn clouds_past_the_buffer_limit_keep_a_prefix_that_fits() {
        let limits = wgpu::Limits {
            max_buffer_size: 24 * 1000 + 5,
            ..wgpu::Limits::downlevel_webgl2_defaults()
        };
        assert_eq!(instance_budget(&limits), 1000);
        let cloud = PointCloud {
            positions_in_camera: (0..5000).map(|i| [i as f32 * 1e-3, 0.0, 1.0]).collect(),
            colors: vec![[10, 20, 30]; 5000],
            pixels: None,
        };
        let (mut ordered, mut ends) =
            order_for_level_of_detail(&build_point_instances(&cloud, 0.01));
        let dropped = fit_to_budget(&mut ordered, &mut ends, instance_budget(&limits));
        assert_eq!((dropped, ordered.len()), (4000, 1000));
        assert!(ends.iter().all(|&e| e <= 1000));
        assert_eq!(*ends.last().unwrap(), 1000);
    }
}

//! The 3D view renderer (modeled on rerun's `re_renderer`).
//!
//! Each frame the app fills a [`ViewScene`]; [`ViewRenderer::render_view`] draws it with depth
//! testing into an offscreen [`target::ViewTarget`] (inside the egui paint callback's `prepare`),
//! and [`ViewRenderer::paint_view`] composites that target into egui's render pass.
//! One file per GPU primitive; everything runs on WebGL2 (instancing from vertex buffers,
//! no storage buffers, no compute).

pub mod camera;
pub mod composite;
pub mod depth_mesh;
pub mod growable_buffer;
pub mod lines;
pub mod mesh;
pub mod point_cloud;
pub mod target;

use std::collections::HashMap;
use std::sync::Arc;

use lilac_core::geometry::PointCloud;

pub use camera::OrbitCamera;
pub use composite::OutputConfig;
pub use growable_buffer::GrowableVertexBuffer;
use target::ViewTarget;

/// A polyline drawn with a constant screen-space width.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LineStrip {
    /// World (OpenCV camera frame) points, metres.
    pub points: Vec<[f32; 3]>,
    /// sRGB colour (alpha ignored: lines are opaque).
    pub color: [u8; 4],
    /// Width in UI points (logical pixels).
    pub width_px: f32,
}

/// Unit shapes available to [`MeshInstance`] (see [`mesh`] for their extents).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum MeshShape {
    /// `[-0.5, 0.5]^3`.
    Box,
    /// Radius 0.5, `z ∈ [-0.5, 0.5]`.
    Cylinder,
}

/// One placed, scaled and coloured unit shape.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeshInstance {
    pub shape: MeshShape,
    /// Column-major (as nalgebra's `Matrix4::into()`), may include scale.
    pub world_from_model: [[f32; 4]; 4],
    /// sRGB colour (alpha ignored).
    pub color: [u8; 4],
}

impl MeshInstance {
    /// A unit shape scaled by `size_m` and placed by the column-major `world_from_local` pose.
    pub fn scaled(
        shape: MeshShape,
        world_from_local: [[f32; 4]; 4],
        size_m: [f32; 3],
        color: [u8; 4],
    ) -> Self {
        let mut world_from_model = world_from_local;
        for (column, scale) in world_from_model.iter_mut().zip(size_m) {
            for value in column.iter_mut().take(3) {
                *value *= scale;
            }
        }
        Self {
            shape,
            world_from_model,
            color,
        }
    }
}

/// Everything one 3D view shows this frame.
#[derive(Clone, Debug)]
pub struct ViewScene {
    /// A point cloud and its version id: the GPU copy is re-uploaded only when the id changes.
    pub point_cloud: Option<(u64, Arc<PointCloud>)>,
    pub lines: Vec<LineStrip>,
    pub meshes: Vec<MeshInstance>,
    /// sRGB background colour.
    pub background: [u8; 4],
    /// Points are never drawn smaller than this radius (physical pixels).
    pub point_min_radius_px: f32,
    /// At most about this many *visible* points are drawn (a random subsample with larger discs,
    /// at least 1/32 of the cloud);
    /// `None`: the renderer's default (all on GPUs, [`SOFTWARE_POINT_BUDGET`] on CPU adapters).
    pub point_budget: Option<usize>,
}

impl Default for ViewScene {
    fn default() -> Self {
        Self {
            point_cloud: None,
            lines: Vec::new(),
            meshes: Vec::new(),
            background: crate::theme::VIEW3D_BACKGROUND,
            point_min_radius_px: 0.75,
            point_budget: None,
        }
    }
}

/// Per-frame uniforms shared by all 3D pipelines (keep in sync with `FrameUniforms` in `shaders/frame.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct FrameUniforms {
    pub clip_from_world: [[f32; 4]; 4],
    pub camera_right_world: [f32; 4],
    pub camera_down_world: [f32; 4],
    /// Unit vector towards the light (a head light above-left of the eye).
    pub light_dir_world: [f32; 4],
    pub viewport_size_px: [f32; 2],
    pub focal_length_px: f32,
    pub near_plane_m: f32,
    pub pixels_per_point: f32,
    pub point_min_radius_px: f32,
    /// Multiplies point radii (level-of-detail compensation).
    pub point_radius_scale: f32,
    pub _padding: f32,
}

impl FrameUniforms {
    /// Uniforms for `camera` looking into a `size_px` viewport.
    pub fn new(
        camera: &OrbitCamera,
        size_px: [u32; 2],
        pixels_per_point: f32,
        point_min_radius_px: f32,
    ) -> Self {
        let [w, h] = [size_px[0].max(1) as f32, size_px[1].max(1) as f32];
        let [right, down, forward] = camera.basis();
        let light = (-forward - 0.6 * down - 0.3 * right).normalize();
        Self {
            clip_from_world: camera.clip_from_world(w / h).into(),
            camera_right_world: [right.x, right.y, right.z, 0.0],
            camera_down_world: [down.x, down.y, down.z, 0.0],
            light_dir_world: [light.x, light.y, light.z, 0.0],
            viewport_size_px: [w, h],
            focal_length_px: camera.focal_length_px(h),
            near_plane_m: OrbitCamera::NEAR_PLANE_M,
            pixels_per_point: if pixels_per_point.is_finite() && pixels_per_point > 0.0 {
                pixels_per_point
            } else {
                1.0
            },
            point_min_radius_px: point_min_radius_px.max(0.0),
            point_radius_scale: 1.0,
            _padding: 0.0,
        }
    }
}

// Keep in sync with the WGSL `FrameUniforms` (std140-compatible: 144 bytes).
const _: () = assert!(std::mem::size_of::<FrameUniforms>() == 144);

/// Reverse-Z depth test shared by the 3D pipelines.
pub(crate) fn depth_stencil_state() -> wgpu::DepthStencilState {
    wgpu::DepthStencilState {
        format: target::VIEW_DEPTH_FORMAT,
        depth_write_enabled: Some(true),
        depth_compare: Some(wgpu::CompareFunction::GreaterEqual),
        stencil: wgpu::StencilState::default(),
        bias: wgpu::DepthBiasState::default(),
    }
}

/// The linear value (0..=1) of an sRGB-encoded u8 channel (the sRGB transfer function).
pub(crate) fn linear_from_srgb(c: u8) -> f64 {
    let c = c as f64 / 255.0;
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Converts an sRGB u8 colour to a linear wgpu clear colour.
fn linear_clear_color(srgb: [u8; 4]) -> wgpu::Color {
    wgpu::Color {
        r: linear_from_srgb(srgb[0]),
        g: linear_from_srgb(srgb[1]),
        b: linear_from_srgb(srgb[2]),
        a: 1.0,
    }
}

/// A bind group layout of one filterable 2D texture (binding 0) and its sampler (binding 1), read
/// by a fragment shader: the composite pass's view target, the depth mesh's colour image.
fn texture_sampler_layout(device: &wgpu::Device, label: &str) -> wgpu::BindGroupLayout {
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some(label),
        entries: &[
            wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Texture {
                    multisampled: false,
                    sample_type: wgpu::TextureSampleType::Float { filterable: true },
                    view_dimension: wgpu::TextureViewDimension::D2,
                },
                count: None,
            },
            wgpu::BindGroupLayoutEntry {
                binding: 1,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                count: None,
            },
        ],
    })
}

/// Default [`ViewScene::point_budget`] on software rasterisers (lavapipe/llvmpipe), which are
/// bound by per-primitive setup (~0.3-0.5 µs per visible point): primitives (discs, or a depth
/// mesh's triangles and edge points; see `depth_mesh`). 40k keeps a frame of a VGA depth cloud
/// (a stride-6 mesh) within 16 ms on lavapipe with a margin for a busy machine (`lilac-studio
/// --bench-view 307200`: a stride-4 mesh, the level for 60k, took 13-23 ms in five runs); the
/// bundled 256 × 256 scenes stay at stride 2.
pub const SOFTWARE_POINT_BUDGET: usize = 40_000;

/// What the last [`ViewRenderer::render_view`] drew.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ViewFrameStats {
    pub points_total: u32,
    pub points_drawn: u32,
    pub points_as_pixels: bool,
    /// Whether the discs (when not pixels) came from the expanded buffer.
    pub points_expanded: bool,
    /// The depth mesh's grid stride and triangles, when the cloud was drawn as one (then
    /// `points_drawn` counts its edge points).
    pub mesh_stride: Option<u32>,
    pub mesh_triangles: u32,
    pub line_segments: u32,
    pub mesh_instances: u32,
}

/// Point clouds kept on the GPU at once (least recently used are dropped).
const MAX_CACHED_POINT_CLOUDS: usize = 4;
/// Views (offscreen targets) kept at once.
const MAX_VIEWS: usize = 8;

struct CachedPointCloud {
    gpu: point_cloud::GpuPointCloud,
    last_used: u64,
}

/// GPU state of one 3D view (one widget).
struct ViewState {
    target: ViewTarget,
    composite_bind_group: wgpu::BindGroup,
    frame_uniforms: wgpu::Buffer,
    frame_bind_group: wgpu::BindGroup,
    line_instances: GrowableVertexBuffer,
    mesh_instances: GrowableVertexBuffer,
    last_used: u64,
}

impl ViewState {
    /// The state of a new view around `target`, with its own frame uniforms and instance buffers.
    fn new(
        device: &wgpu::Device,
        frame_layout: &wgpu::BindGroupLayout,
        target: ViewTarget,
        composite_bind_group: wgpu::BindGroup,
        now: u64,
    ) -> Self {
        let frame_uniforms = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("view_frame_uniforms"),
            size: std::mem::size_of::<FrameUniforms>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let frame_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("view_frame"),
            layout: frame_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: frame_uniforms.as_entire_binding(),
            }],
        });
        Self {
            target,
            composite_bind_group,
            frame_uniforms,
            frame_bind_group,
            line_instances: GrowableVertexBuffer::new("line_instances"),
            mesh_instances: GrowableVertexBuffer::new("mesh_instances"),
            last_used: now,
        }
    }

    /// Step 3 of [`ViewRenderer::render_view`]: writes this frame's uniforms; with a cloud (and
    /// its point budget), chooses how to draw it and returns that choice.
    fn write_frame_uniforms(
        &self,
        queue: &wgpu::Queue,
        camera: &OrbitCamera,
        scene: &ViewScene,
        size_px: [u32; 2],
        pixels_per_point: f32,
        cloud: Option<(&point_cloud::GpuPointCloud, usize)>,
    ) -> Option<point_cloud::PointDraw> {
        // The target may be smaller than requested (clamped); points and lines keep their
        // on-screen size by scaling pixels-per-point with it.
        let target_scale = self.target.size_px[1] as f32 / size_px[1].max(1) as f32;
        let mut uniforms = FrameUniforms::new(
            camera,
            self.target.size_px,
            pixels_per_point * target_scale,
            scene.point_min_radius_px * target_scale,
        );
        let point_draw = cloud.map(|(cloud, budget)| {
            let clip_from_world = camera.clip_from_world(self.target.aspect());
            point_cloud::PointDraw::choose(
                cloud,
                budget,
                &clip_from_world,
                uniforms.focal_length_px,
            )
        });
        if let Some(how) = point_draw {
            uniforms.point_radius_scale = how.radius_scale;
        }
        queue.write_buffer(&self.frame_uniforms, 0, bytemuck::bytes_of(&uniforms));
        point_draw
    }

    /// Step 4 of [`ViewRenderer::render_view`]: flattens the scene's lines and meshes into
    /// instances and writes them into this view's buffers.
    fn upload_instances(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        scene: &ViewScene,
    ) -> FrameInstances {
        let segments = lines::build_line_segments(&scene.lines);
        let line_buffer = self
            .line_instances
            .write(device, queue, bytemuck::cast_slice(&segments))
            .cloned();
        let (mesh_instances, box_count) = mesh::build_mesh_instances(&scene.meshes);
        let mesh_buffer = self
            .mesh_instances
            .write(device, queue, bytemuck::cast_slice(&mesh_instances))
            .cloned();
        FrameInstances {
            line_buffer,
            line_segments: segments.len() as u32,
            mesh_buffer,
            box_count,
            mesh_instances: mesh_instances.len() as u32,
        }
    }
}

/// The line and mesh instances of one frame, as uploaded by [`ViewState::upload_instances`].
struct FrameInstances {
    /// `None` when there are no segments.
    line_buffer: Option<wgpu::Buffer>,
    line_segments: u32,
    /// `None` when there are no meshes.
    mesh_buffer: Option<wgpu::Buffer>,
    /// The first `box_count` mesh instances are boxes, the rest cylinders.
    box_count: u32,
    mesh_instances: u32,
}

/// The pipelines that draw into a view target.
struct ScenePipelines {
    point_cloud: point_cloud::PointCloudRenderer,
    depth_mesh: depth_mesh::DepthMeshRenderer,
    lines: lines::LineRenderer,
    mesh: mesh::MeshRenderer,
}

impl ScenePipelines {
    /// Step 5 of [`ViewRenderer::render_view`]: clears the view's target to `background` (and
    /// its depth) and draws the meshes, then the points, then the lines.
    fn record_pass(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        view: &ViewState,
        background: [u8; 4],
        points: Option<(&point_cloud::GpuPointCloud, point_cloud::PointDraw)>,
        instances: &FrameInstances,
    ) {
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("view3d"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &view.target.color_view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(linear_clear_color(background)),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &view.target.depth_view,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(0.0),
                    store: wgpu::StoreOp::Discard,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_bind_group(0, &view.frame_bind_group, &[]);
        if let Some(buffer) = &instances.mesh_buffer {
            self.mesh.draw(
                &mut pass,
                buffer,
                instances.box_count,
                instances.mesh_instances,
            );
        }
        if let Some((cloud, how)) = points {
            // A depth mesh's triangles (its texture at group 1), then its edge points or the
            // cloud's discs.
            if let (Some(mesh), Some(level)) = (&cloud.mesh, how.mesh_level) {
                self.depth_mesh.draw(&mut pass, mesh, level);
            }
            self.point_cloud.draw(&mut pass, cloud, how);
        }
        if let Some(buffer) = &instances.line_buffer {
            self.lines.draw(&mut pass, buffer, instances.line_segments);
        }
    }
}

/// Pipelines, cached point clouds and per-view targets. Create once (see [`install`]).
pub struct ViewRenderer {
    frame_layout: wgpu::BindGroupLayout,
    pipelines: ScenePipelines,
    composite_renderer: composite::CompositeRenderer,
    point_clouds: HashMap<u64, CachedPointCloud>,
    views: HashMap<u64, ViewState>,
    render_count: u64,
    point_cloud_uploads: u64,
    default_point_budget: Option<usize>,
    disc_geometry: point_cloud::DiscGeometry,
    last_stats: ViewFrameStats,
}

impl ViewRenderer {
    /// Creates all pipelines; `output` describes the pass [`Self::paint_view`] draws into.
    pub fn new(device: &wgpu::Device, output: OutputConfig) -> Self {
        let frame_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("view_frame"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX | wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: wgpu::BufferSize::new(
                        std::mem::size_of::<FrameUniforms>() as u64
                    ),
                },
                count: None,
            }],
        });
        Self {
            pipelines: ScenePipelines {
                point_cloud: point_cloud::PointCloudRenderer::new(device, &frame_layout),
                depth_mesh: depth_mesh::DepthMeshRenderer::new(device, &frame_layout),
                lines: lines::LineRenderer::new(device, &frame_layout),
                mesh: mesh::MeshRenderer::new(device, &frame_layout),
            },
            composite_renderer: composite::CompositeRenderer::new(device, output),
            frame_layout,
            point_clouds: HashMap::new(),
            views: HashMap::new(),
            render_count: 0,
            point_cloud_uploads: 0,
            default_point_budget: None,
            disc_geometry: point_cloud::DiscGeometry::Instanced,
            last_stats: ViewFrameStats::default(),
        }
    }

    /// Sets the point budget used when a scene has none (`None`: draw all points).
    pub fn set_default_point_budget(&mut self, budget: Option<usize>) {
        self.default_point_budget = budget;
    }

    /// How discs are drawn from now on (clouds already on the GPU are uploaded again).
    pub fn set_disc_geometry(&mut self, geometry: point_cloud::DiscGeometry) {
        if geometry != self.disc_geometry {
            self.disc_geometry = geometry;
            self.point_clouds.clear();
        }
    }

    /// Settings for `adapter`: on a CPU adapter (lavapipe natively, SwiftShader in a browser
    /// without a GPU) the default point budget is [`SOFTWARE_POINT_BUDGET`] and discs are drawn
    /// from the expanded buffer (see `point_cloud`).
    pub fn configure_for_adapter(&mut self, adapter: &wgpu::AdapterInfo) {
        if adapter.device_type == wgpu::DeviceType::Cpu {
            self.set_default_point_budget(Some(SOFTWARE_POINT_BUDGET));
        }
        self.set_disc_geometry(point_cloud::DiscGeometry::for_adapter(adapter));
    }

    /// The budget used when a scene has none.
    pub fn default_point_budget(&self) -> Option<usize> {
        self.default_point_budget
    }

    /// What the last [`Self::render_view`] drew.
    pub fn last_stats(&self) -> ViewFrameStats {
        self.last_stats
    }

    /// How many point clouds were uploaded so far (each cloud id once while it stays cached).
    pub fn point_cloud_uploads(&self) -> u64 {
        self.point_cloud_uploads
    }

    /// The offscreen target of view `view_id`, once rendered.
    pub fn view_target(&self, view_id: u64) -> Option<&ViewTarget> {
        self.views.get(&view_id).map(|v| &v.target)
    }

    /// Renders `scene` seen by `camera` into the offscreen target of `view_id` (re-created when
    /// `size_px` changes), recording into `encoder`.
    ///
    /// In order: upload the point cloud (once per id), prepare the view's target, write the
    /// frame uniforms (choosing how many points to draw), upload the line and mesh instances,
    /// record the render pass. [`Self::paint_view`] composites the result later.
    #[allow(clippy::too_many_arguments)]
    pub fn render_view(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        encoder: &mut wgpu::CommandEncoder,
        view_id: u64,
        size_px: [u32; 2],
        pixels_per_point: f32,
        camera: &OrbitCamera,
        scene: &ViewScene,
    ) {
        self.render_count += 1;
        let now = self.render_count;
        if let Some((cloud_id, cloud)) = &scene.point_cloud {
            self.upload_point_cloud(device, queue, *cloud_id, cloud, now);
        }
        self.prepare_view_target(device, view_id, size_px, now);
        let Some(view) = self.views.get_mut(&view_id) else {
            return;
        };
        view.last_used = now;

        let cloud = scene
            .point_cloud
            .as_ref()
            .and_then(|(id, _)| self.point_clouds.get(id))
            .map(|cached| &cached.gpu);
        let budget = scene
            .point_budget
            .or(self.default_point_budget)
            .unwrap_or(usize::MAX);
        let point_draw = view.write_frame_uniforms(
            queue,
            camera,
            scene,
            size_px,
            pixels_per_point,
            cloud.map(|c| (c, budget)),
        );
        let instances = view.upload_instances(device, queue, scene);
        let points = cloud.zip(point_draw);
        self.pipelines
            .record_pass(encoder, view, scene.background, points, &instances);

        let mesh_level = cloud
            .zip(point_draw)
            .and_then(|(c, d)| c.mesh.as_ref()?.levels.get(d.mesh_level?));
        self.last_stats = ViewFrameStats {
            points_total: cloud.map_or(0, |c| c.count),
            points_drawn: point_draw.map_or(0, |d| d.count),
            points_as_pixels: point_draw.is_some_and(|d| d.as_pixels),
            points_expanded: cloud.is_some_and(|c| c.expanded.is_some()),
            mesh_stride: mesh_level.map(|l| l.stride),
            mesh_triangles: mesh_level.map_or(0, |l| l.triangles),
            line_segments: instances.line_segments,
            mesh_instances: instances.mesh_instances,
        };
    }

    /// Step 1 of [`Self::render_view`]: uploads `cloud` unless `cloud_id` is cached (evicting the
    /// least recently used cloud when the cache is full); marks it used at `now`.
    fn upload_point_cloud(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        cloud_id: u64,
        cloud: &PointCloud,
        now: u64,
    ) {
        if let Some(cached) = self.point_clouds.get_mut(&cloud_id) {
            cached.last_used = now;
            return;
        }
        if self.point_clouds.len() >= MAX_CACHED_POINT_CLOUDS {
            evict_oldest(&mut self.point_clouds, |c| c.last_used);
        }
        let instances =
            point_cloud::build_point_instances(cloud, point_cloud::DEFAULT_RADIUS_PER_DEPTH);
        // Software rasterisers draw depth-camera clouds as a mesh (see `depth_mesh`); such a
        // cloud needs no expanded disc buffer (its edge points have their own).
        let mesh = (self.disc_geometry == point_cloud::DiscGeometry::Expanded)
            .then(|| {
                self.pipelines.depth_mesh.upload(
                    device,
                    queue,
                    cloud,
                    point_cloud::DEFAULT_RADIUS_PER_DEPTH,
                )
            })
            .flatten();
        let geometry = match mesh {
            Some(_) => point_cloud::DiscGeometry::Instanced,
            None => self.disc_geometry,
        };
        let mut gpu = point_cloud::GpuPointCloud::upload(device, &instances, geometry);
        gpu.mesh = mesh;
        self.point_clouds.insert(
            cloud_id,
            CachedPointCloud {
                gpu,
                last_used: now,
            },
        );
        self.point_cloud_uploads += 1;
    }

    /// Step 2 of [`Self::render_view`]: makes sure `view_id` has a target of `size_px` (evicting
    /// the least recently used view when there are too many), creating its state on first use.
    fn prepare_view_target(
        &mut self,
        device: &wgpu::Device,
        view_id: u64,
        size_px: [u32; 2],
        now: u64,
    ) {
        if !self.views.contains_key(&view_id) && self.views.len() >= MAX_VIEWS {
            evict_oldest(&mut self.views, |v| v.last_used);
        }
        let needs_new_target = self
            .views
            .get(&view_id)
            .is_none_or(|v| !v.target.matches(size_px));
        if !needs_new_target {
            return;
        }
        let target = ViewTarget::new(device, size_px);
        let composite_bind_group = self
            .composite_renderer
            .bind_group(device, &target.color_view);
        match self.views.get_mut(&view_id) {
            Some(view) => {
                view.target = target;
                view.composite_bind_group = composite_bind_group;
            }
            None => {
                let view = ViewState::new(
                    device,
                    &self.frame_layout,
                    target,
                    composite_bind_group,
                    now,
                );
                self.views.insert(view_id, view);
            }
        }
    }

    /// Composites the last render of `view_id` over the pass's current viewport.
    pub fn paint_view(&self, view_id: u64, pass: &mut wgpu::RenderPass<'_>) {
        if let Some(view) = self.views.get(&view_id) {
            self.composite_renderer
                .draw(pass, &view.composite_bind_group);
        }
    }
}

fn evict_oldest<V>(map: &mut HashMap<u64, V>, last_used: impl Fn(&V) -> u64) {
    if let Some(oldest) = map
        .iter()
        .min_by_key(|(_, v)| last_used(v))
        .map(|(k, _)| *k)
    {
        map.remove(&oldest);
    }
}

/// Creates the [`ViewRenderer`] for egui's default render pass (no MSAA, no depth buffer) and
/// stores it in egui-wgpu's callback resources. Call once, e.g. from the eframe creation context.
/// Configured for the adapter ([`ViewRenderer::configure_for_adapter`]).
pub fn install(render_state: &egui_wgpu::RenderState) {
    install_with_output(render_state, OutputConfig::new(render_state.target_format));
}

/// Like [`install`], for an eframe set up with `multisampling` or a `depth_buffer`: pass the
/// same values (e.g. `depth_stencil_format: egui_wgpu::depth_format_from_bits(depth, stencil)`).
pub fn install_with_output(render_state: &egui_wgpu::RenderState, output: OutputConfig) {
    let mut renderer = ViewRenderer::new(&render_state.device, output);
    renderer.configure_for_adapter(&render_state.adapter.get_info());
    render_state
        .renderer
        .write()
        .callback_resources
        .insert(renderer);
}

/// The egui paint callback of one 3D view: renders in `prepare`, composites in `paint`.
pub struct ViewCallback {
    pub view_id: u64,
    /// The callback rectangle in UI points (used for the target size).
    pub rect: egui::Rect,
    pub camera: OrbitCamera,
    pub scene: ViewScene,
}

impl egui_wgpu::CallbackTrait for ViewCallback {
    fn prepare(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        screen_descriptor: &egui_wgpu::ScreenDescriptor,
        egui_encoder: &mut wgpu::CommandEncoder,
        callback_resources: &mut egui_wgpu::CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        let Some(renderer) = callback_resources.get_mut::<ViewRenderer>() else {
            static WARNED: std::sync::atomic::AtomicBool =
                std::sync::atomic::AtomicBool::new(false);
            if !WARNED.swap(true, std::sync::atomic::Ordering::Relaxed) {
                log::warn!(
                    "3D view: no ViewRenderer installed (call lilac_studio::render::install)"
                );
            }
            return Vec::new();
        };
        let ppp = screen_descriptor.pixels_per_point;
        let size_px = [
            (self.rect.width() * ppp).round().max(1.0) as u32,
            (self.rect.height() * ppp).round().max(1.0) as u32,
        ];
        renderer.render_view(
            device,
            queue,
            egui_encoder,
            self.view_id,
            size_px,
            ppp,
            &self.camera,
            &self.scene,
        );
        Vec::new()
    }

    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        render_pass: &mut wgpu::RenderPass<'static>,
        callback_resources: &egui_wgpu::CallbackResources,
    ) {
        if let Some(renderer) = callback_resources.get::<ViewRenderer>() {
            renderer.paint_view(self.view_id, render_pass);
        }
    }
}

#[cfg(test)]
mod tests;

/// The WGSL source each pipeline compiles. WGSL has no include, so the 3D shaders are the shared
/// frame block (`shaders/frame.wgsl`) followed by the shader's own file; tests/shaders.rs validates
/// exactly these sources.
pub mod shader {
    /// The shared `FrameUniforms` block and its binding.
    pub const FRAME: &str = include_str!("../../../shaders/frame.wgsl");
    pub const POINT_CLOUD: &str = concat!(
        include_str!("../../../shaders/frame.wgsl"),
        include_str!("../../../shaders/point_cloud.wgsl")
    );
    pub const LINES: &str = concat!(
        include_str!("../../../shaders/frame.wgsl"),
        include_str!("../../../shaders/lines.wgsl")
    );
    pub const MESH: &str = concat!(
        include_str!("../../../shaders/frame.wgsl"),
        include_str!("../../../shaders/mesh.wgsl")
    );
    pub const DEPTH_MESH: &str = concat!(
        include_str!("../../../shaders/frame.wgsl"),
        include_str!("../../../shaders/depth_mesh.wgsl")
    );
    pub const COMPOSITE: &str = include_str!("../../../shaders/composite.wgsl");
    /// Every pipeline's source, by the file it is built around.
    pub const ALL: [(&str, &str); 5] = [
        ("point_cloud.wgsl", POINT_CLOUD),
        ("depth_mesh.wgsl", DEPTH_MESH),
        ("lines.wgsl", LINES),
        ("mesh.wgsl", MESH),
        ("composite.wgsl", COMPOSITE),
    ];
}

//! Coloured point clouds drawn as instanced camera-facing discs.
//!
//! Instance data lives in a vertex buffer uploaded once per cloud version (WebGL2 has no
//! storage buffers in vertex shaders); each instance is expanded to a 6-vertex quad.

use wgpu::util::DeviceExt as _;

use lilac_core::geometry::PointCloud;

use super::{depth_stencil_state, FrameUniforms};
use super::target::VIEW_COLOR_FORMAT;

/// Default world radius of a point per metre of depth (about half a VGA pixel's footprint at
/// `fx ≈ 500`, slightly enlarged so neighbouring points close the surface).
pub const DEFAULT_RADIUS_PER_DEPTH: f32 = 1.4e-3;

/// One point on the GPU: position and radius (metres), sRGB colour.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct PointInstance {
    pub position_radius: [f32; 4],
    pub color: [u8; 4],
}

impl PointInstance {
    const ATTRIBUTES: [wgpu::VertexAttribute; 2] = wgpu::vertex_attr_array![0 => Float32x4, 1 => Unorm8x4];

    fn layout() -> wgpu::VertexBufferLayout<'static> {
        wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<Self>() as wgpu::BufferAddress,
            step_mode: wgpu::VertexStepMode::Instance,
            attributes: &Self::ATTRIBUTES,
        }
    }
}

/// Builds GPU instances for `cloud`: radius `radius_per_depth * |z|` (at least 1 mm); points
/// with non-finite coordinates are skipped.
pub fn build_point_instances(cloud: &PointCloud, radius_per_depth: f32) -> Vec<PointInstance> {
    cloud
        .positions_in_camera
        .iter()
        .zip(cloud.colors.iter().chain(std::iter::repeat(&[200, 200, 200])))
        .filter(|(p, _)| p.iter().all(|v| v.is_finite()))
        .map(|(p, c)| PointInstance {
            position_radius: [p[0], p[1], p[2], (p[2].abs() * radius_per_depth).max(1e-3)],
            color: [c[0], c[1], c[2], 255],
        })
        .collect()
}

/// A point cloud uploaded to the GPU.
pub struct GpuPointCloud {
    pub instances: wgpu::Buffer,
    pub count: u32,
}

impl GpuPointCloud {
    /// Uploads instances (an empty cloud gets a 1-instance dummy buffer and draws nothing).
    pub fn upload(device: &wgpu::Device, instances: &[PointInstance]) -> Self {
        let dummy = [<PointInstance as bytemuck::Zeroable>::zeroed()];
        let contents: &[PointInstance] = if instances.is_empty() { &dummy } else { instances };
        let buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("point_cloud_instances"),
            contents: bytemuck::cast_slice(contents),
            usage: wgpu::BufferUsages::VERTEX,
        });
        Self { instances: buffer, count: instances.len() as u32 }
    }
}

/// Pipeline drawing [`GpuPointCloud`]s into a view target.
pub struct PointCloudRenderer {
    pipeline: wgpu::RenderPipeline,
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
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("point_cloud"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: &[Some(PointInstance::layout())],
            },
            primitive: wgpu::PrimitiveState { topology: wgpu::PrimitiveTopology::TriangleList, ..Default::default() },
            depth_stencil: Some(depth_stencil_state()),
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs_main"),
                compilation_options: Default::default(),
                targets: &[Some(VIEW_COLOR_FORMAT.into())],
            }),
            multiview_mask: None,
            cache: None,
        });
        Self { pipeline }
    }

    /// Records the draw of `cloud`; the frame bind group must already be set at group 0.
    pub fn draw(&self, pass: &mut wgpu::RenderPass<'_>, cloud: &GpuPointCloud) {
        if cloud.count == 0 {
            return;
        }
        pass.set_pipeline(&self.pipeline);
        pass.set_vertex_buffer(0, cloud.instances.slice(..));
        pass.draw(0..6, 0..cloud.count);
    }
}

// Keep the GPU layout in sync with point_cloud.wgsl.
const _: () = assert!(std::mem::size_of::<PointInstance>() == 20);
const _: () = assert!(std::mem::size_of::<FrameUniforms>() % 16 == 0);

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
        assert_eq!(instances[0].color, [10, 20, 30, 255]);
        assert!((instances[0].position_radius[3] - 0.02).abs() < 1e-6);
        assert!((instances[1].position_radius[3] - 0.005).abs() < 1e-6);
    }
}

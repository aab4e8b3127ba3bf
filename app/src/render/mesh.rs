//! Instanced unit boxes and cylinders with Lambert shading (robot links, grippers, tables).
//!
//! Unit shapes: the box spans `[-0.5, 0.5]^3`; the cylinder has radius 0.5 and spans
//! `z ∈ [-0.5, 0.5]`. A [`super::MeshInstance`]'s `world_from_model` scales and places them.

use wgpu::util::DeviceExt as _;

use super::target::VIEW_COLOR_FORMAT;
use super::{depth_stencil_state, MeshInstance, MeshShape};

/// Segments around a cylinder.
const CYLINDER_SEGMENTS: u32 = 32;

/// One vertex of a unit shape.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct MeshVertex {
    pub position_model: [f32; 3],
    pub normal_model: [f32; 3],
}

impl MeshVertex {
    const ATTRIBUTES: [wgpu::VertexAttribute; 2] =
        wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3];
}

/// One shape instance on the GPU: column-major `world_from_model`, sRGB colour.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct MeshInstanceGpu {
    pub world_from_model: [[f32; 4]; 4],
    pub color: [u8; 4],
}

impl MeshInstanceGpu {
    const ATTRIBUTES: [wgpu::VertexAttribute; 5] = wgpu::vertex_attr_array![2 => Float32x4, 3 => Float32x4, 4 => Float32x4, 5 => Float32x4, 6 => Unorm8x4];
}

const _: () = assert!(std::mem::size_of::<MeshInstanceGpu>() == 68);

/// Vertices and triangle indices of a unit shape.
pub struct ShapeGeometry {
    pub vertices: Vec<MeshVertex>,
    pub indices: Vec<u32>,
}

/// The unit box: 24 vertices (flat normals per face), 12 triangles.
pub fn unit_box() -> ShapeGeometry {
    let mut vertices = Vec::with_capacity(24);
    let mut indices = Vec::with_capacity(36);
    // For each face: normal axis and sign; two tangents spanning the face.
    for axis in 0..3 {
        for sign in [-1.0f32, 1.0] {
            let mut normal = [0.0; 3];
            normal[axis] = sign;
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            let base = vertices.len() as u32;
            for (a, b) in [(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)] {
                let mut p = [0.0; 3];
                p[axis] = 0.5 * sign;
                p[u] = a;
                p[v] = b;
                vertices.push(MeshVertex {
                    position_model: p,
                    normal_model: normal,
                });
            }
            indices.extend_from_slice(&[base, base + 1, base + 2, base, base + 2, base + 3]);
        }
    }
    ShapeGeometry { vertices, indices }
}

/// The unit cylinder along z with smooth side normals and flat caps.
pub fn unit_cylinder(segments: u32) -> ShapeGeometry {
    let n = segments.max(3);
    let mut vertices = Vec::new();
    let mut indices = Vec::new();
    let angle = |i: u32| i as f32 / n as f32 * std::f32::consts::TAU;
    // Side: two rings.
    for i in 0..=n {
        let (s, c) = angle(i).sin_cos();
        for z in [-0.5, 0.5] {
            vertices.push(MeshVertex {
                position_model: [0.5 * c, 0.5 * s, z],
                normal_model: [c, s, 0.0],
            });
        }
    }
    for i in 0..n {
        let k = 2 * i;
        indices.extend_from_slice(&[k, k + 2, k + 1, k + 1, k + 2, k + 3]);
    }
    // Caps: centre + ring each.
    for z in [-0.5f32, 0.5] {
        let normal = [0.0, 0.0, z.signum()];
        let centre = vertices.len() as u32;
        vertices.push(MeshVertex {
            position_model: [0.0, 0.0, z],
            normal_model: normal,
        });
        for i in 0..n {
            let (s, c) = angle(i).sin_cos();
            vertices.push(MeshVertex {
                position_model: [0.5 * c, 0.5 * s, z],
                normal_model: normal,
            });
        }
        for i in 0..n {
            let a = centre + 1 + i;
            let b = centre + 1 + (i + 1) % n;
            indices.extend_from_slice(&[centre, a, b]);
        }
    }
    ShapeGeometry { vertices, indices }
}

/// Groups instances by shape: returns GPU instances (boxes first) and the box count.
pub fn build_mesh_instances(meshes: &[MeshInstance]) -> (Vec<MeshInstanceGpu>, u32) {
    let to_gpu = |m: &MeshInstance| MeshInstanceGpu {
        world_from_model: m.world_from_model,
        color: m.color,
    };
    let valid = |m: &&MeshInstance| m.world_from_model.iter().flatten().all(|v| v.is_finite());
    let mut instances: Vec<MeshInstanceGpu> = meshes
        .iter()
        .filter(valid)
        .filter(|m| m.shape == MeshShape::Box)
        .map(to_gpu)
        .collect();
    let box_count = instances.len() as u32;
    instances.extend(
        meshes
            .iter()
            .filter(valid)
            .filter(|m| m.shape == MeshShape::Cylinder)
            .map(to_gpu),
    );
    (instances, box_count)
}

struct GpuShape {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    index_count: u32,
}

impl GpuShape {
    fn upload(device: &wgpu::Device, label: &str, geometry: &ShapeGeometry) -> Self {
        let vertices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: bytemuck::cast_slice(&geometry.vertices),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let indices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: bytemuck::cast_slice(&geometry.indices),
            usage: wgpu::BufferUsages::INDEX,
        });
        Self {
            vertices,
            indices,
            index_count: geometry.indices.len() as u32,
        }
    }
}

/// Pipeline and unit-shape buffers for instanced meshes.
pub struct MeshRenderer {
    pipeline: wgpu::RenderPipeline,
    unit_box: GpuShape,
    unit_cylinder: GpuShape,
}

impl MeshRenderer {
    pub fn new(device: &wgpu::Device, frame_layout: &wgpu::BindGroupLayout) -> Self {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("mesh.wgsl"),
            source: wgpu::ShaderSource::Wgsl(super::shader::MESH.into()),
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("mesh"),
            bind_group_layouts: &[Some(frame_layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("mesh"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: &[
                    Some(wgpu::VertexBufferLayout {
                        array_stride: std::mem::size_of::<MeshVertex>() as wgpu::BufferAddress,
                        step_mode: wgpu::VertexStepMode::Vertex,
                        attributes: &MeshVertex::ATTRIBUTES,
                    }),
                    Some(wgpu::VertexBufferLayout {
                        array_stride: std::mem::size_of::<MeshInstanceGpu>() as wgpu::BufferAddress,
                        step_mode: wgpu::VertexStepMode::Instance,
                        attributes: &MeshInstanceGpu::ATTRIBUTES,
                    }),
                ],
            },
            // No culling: instance transforms may mirror, and the shader lights both sides.
            primitive: wgpu::PrimitiveState {
                topology: wgpu::PrimitiveTopology::TriangleList,
                ..Default::default()
            },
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
        Self {
            pipeline,
            unit_box: GpuShape::upload(device, "unit_box", &unit_box()),
            unit_cylinder: GpuShape::upload(
                device,
                "unit_cylinder",
                &unit_cylinder(CYLINDER_SEGMENTS),
            ),
        }
    }

    /// Draws `total` instances from `instances`, the first `box_count` of which are boxes.
    pub fn draw(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        instances: &wgpu::Buffer,
        box_count: u32,
        total: u32,
    ) {
        if total == 0 {
            return;
        }
        pass.set_pipeline(&self.pipeline);
        pass.set_vertex_buffer(1, instances.slice(..));
        for (shape, range) in [
            (&self.unit_box, 0..box_count),
            (&self.unit_cylinder, box_count..total),
        ] {
            if range.is_empty() {
                continue;
            }
            pass.set_vertex_buffer(0, shape.vertices.slice(..));
            pass.set_index_buffer(shape.indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..shape.index_count, 0, range);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_shapes_are_closed_and_in_bounds() {
        for geometry in [unit_box(), unit_cylinder(16)] {
            assert_eq!(geometry.indices.len() % 3, 0);
            assert!(geometry
                .indices
                .iter()
                .all(|&i| (i as usize) < geometry.vertices.len()));
            for v in &geometry.vertices {
                assert!(v.position_model.iter().all(|c| c.abs() <= 0.5 + 1e-6));
                let len: f32 = v.normal_model.iter().map(|c| c * c).sum::<f32>().sqrt();
                assert!((len - 1.0).abs() < 1e-5);
            }
        }
        assert_eq!(unit_box().indices.len(), 36);
    }

    #[test]
    fn instances_are_grouped_boxes_first() {
        let identity = [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ];
        let meshes = vec![
            MeshInstance {
                shape: MeshShape::Cylinder,
                world_from_model: identity,
                color: [1, 0, 0, 255],
            },
            MeshInstance {
                shape: MeshShape::Box,
                world_from_model: identity,
                color: [2, 0, 0, 255],
            },
            MeshInstance {
                shape: MeshShape::Cylinder,
                world_from_model: identity,
                color: [3, 0, 0, 255],
            },
        ];
        let (instances, box_count) = build_mesh_instances(&meshes);
        assert_eq!(box_count, 1);
        assert_eq!(
            instances.iter().map(|i| i.color[0]).collect::<Vec<_>>(),
            vec![2, 1, 3]
        );
    }
}

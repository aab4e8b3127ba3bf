//! Thick line strips (frustums, axes, tracks, trajectories) as instanced screen-space quads.
//!
//! Strips are flattened into segment instances every frame (they are small) and written into a
//! [`GrowableVertexBuffer`](super::GrowableVertexBuffer).

use super::target::VIEW_COLOR_FORMAT;
use super::{depth_stencil_state, LineStrip};

/// One segment on the GPU: world end points (metres), sRGB colour, width in UI points.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct LineSegmentInstance {
    pub start_world: [f32; 3],
    pub end_world: [f32; 3],
    pub color: [u8; 4],
    pub width_points: f32,
}

impl LineSegmentInstance {
    const ATTRIBUTES: [wgpu::VertexAttribute; 4] =
        wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Unorm8x4, 3 => Float32];

    fn layout() -> wgpu::VertexBufferLayout<'static> {
        wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<Self>() as wgpu::BufferAddress,
            step_mode: wgpu::VertexStepMode::Instance,
            attributes: &Self::ATTRIBUTES,
        }
    }
}

const _: () = assert!(std::mem::size_of::<LineSegmentInstance>() == 32);

/// Flattens strips into segments, skipping non-finite points and strips of fewer than two points.
pub fn build_line_segments(strips: &[LineStrip]) -> Vec<LineSegmentInstance> {
    let mut segments = Vec::with_capacity(
        strips
            .iter()
            .map(|s| s.points.len().saturating_sub(1))
            .sum(),
    );
    for strip in strips {
        if !(strip.width_px.is_finite() && strip.width_px > 0.0) {
            continue;
        }
        for pair in strip.points.windows(2) {
            if pair.iter().flatten().all(|v| v.is_finite()) {
                segments.push(LineSegmentInstance {
                    start_world: pair[0],
                    end_world: pair[1],
                    color: strip.color,
                    width_points: strip.width_px,
                });
            }
        }
    }
    segments
}

/// Pipeline drawing [`LineSegmentInstance`]s into a view target.
pub struct LineRenderer {
    pipeline: wgpu::RenderPipeline,
}

impl LineRenderer {
    pub fn new(device: &wgpu::Device, frame_layout: &wgpu::BindGroupLayout) -> Self {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("lines.wgsl"),
            source: wgpu::ShaderSource::Wgsl(super::shader::LINES.into()),
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("lines"),
            bind_group_layouts: &[Some(frame_layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("lines"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: &[Some(LineSegmentInstance::layout())],
            },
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
        Self { pipeline }
    }

    /// Records the draw of `count` segments from `instances`; frame bind group set at group 0.
    pub fn draw(&self, pass: &mut wgpu::RenderPass<'_>, instances: &wgpu::Buffer, count: u32) {
        if count == 0 {
            return;
        }
        pass.set_pipeline(&self.pipeline);
        pass.set_vertex_buffer(0, instances.slice(..));
        pass.draw(0..6, 0..count);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strips_flatten_into_segments() {
        let strips = vec![
            LineStrip {
                points: vec![[0.0; 3], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]],
                color: [1, 2, 3, 255],
                width_px: 2.0,
            },
            LineStrip {
                points: vec![[0.0; 3]],
                color: [0; 4],
                width_px: 2.0,
            },
            LineStrip {
                points: vec![[0.0; 3], [f32::NAN, 0.0, 0.0], [0.0, 0.0, 1.0]],
                color: [0; 4],
                width_px: 1.0,
            },
        ];
        let segments = build_line_segments(&strips);
        assert_eq!(segments.len(), 2);
        assert_eq!(segments[1].start_world, [1.0, 0.0, 0.0]);
        assert_eq!(segments[1].end_world, [1.0, 1.0, 0.0]);
        assert_eq!(segments[0].color, [1, 2, 3, 255]);
    }
}

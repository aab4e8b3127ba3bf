//! Clouds unprojected from a depth image, drawn as a surface mesh over the image grid on software
//! rasterisers.
//!
//! Software rasterisers (lavapipe natively, SwiftShader in a browser without a GPU) pay per
//! primitive: `lilac-studio --bench-view` measured ~0.3 µs per disc whatever its size (1.8 ms for
//! 1,000 discs, 104 ms for 307,200; without the disc cut-out only a fifth less), so a VGA cloud
//! drawn as discs cannot reach an interactive frame rate there. But a depth-camera cloud is an
//! image: neighbouring pixels are neighbouring surface points wherever the depth is continuous.
//! Such a cloud is drawn here as triangles between grid nodes every `stride` pixels (two per
//! `stride²` pixels), coloured from the image as a texture sampled at the nearest pixel, so every
//! pixel keeps its own colour and only the geometry is coarser.
//!
//! A cell (the `stride × stride` pixels between four nodes, its nodes included) is meshed only if
//! every one of its pixels has depth and the depths stay within [`DEPTH_BREAK_PER_PX`] × stride
//! of the nearest one (relative); a cell across an object's silhouette or a hole is not, and its
//! pixels are drawn as discs as before (the level's *edge points*), so silhouettes stay sharp and
//! no triangle is stretched across a gap. Levels for [`MESH_STRIDES`] are built once per cloud; per
//! frame the renderer draws the finest level whose primitives (triangles + edge points) fit the
//! point budget ([`super::point_cloud::PointDraw::choose`]). GPUs keep drawing discs.
//!
//! WebGL2-compatible: vertex and index buffers, one sRGB texture within the adapter's limit (a
//! larger image keeps the discs), no storage buffers.

use wgpu::util::DeviceExt as _;

use lilac_core::geometry::{PixelGrid, PointCloud};

use super::point_cloud::{build_point_instances_at, expand_for_triangle_list, PointInstance};
use super::target::VIEW_COLOR_FORMAT;

/// Grid strides of the mesh levels, finest first.
pub const MESH_STRIDES: [u32; 5] = [2, 3, 4, 6, 8];

/// A cell is meshed while its depths stay within this fraction of the nearest one per pixel of
/// stride (2 % per pixel: a table seen at a grazing angle stays meshed, an object's edge does not).
pub const DEPTH_BREAK_PER_PX: f32 = 0.02;

/// One mesh vertex: a grid node's position (metres) and its pixel centre in the image (0..1).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct MeshVertex {
    pub position: [f32; 3],
    pub uv: [f32; 2],
}

impl MeshVertex {
    const ATTRIBUTES: [wgpu::VertexAttribute; 2] =
        wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x2];

    fn layout() -> wgpu::VertexBufferLayout<'static> {
        wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<Self>() as wgpu::BufferAddress,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &Self::ATTRIBUTES,
        }
    }
}

/// One level of detail on the CPU.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MeshLevel {
    pub stride: u32,
    pub vertices: Vec<MeshVertex>,
    /// Three per triangle, into `vertices`.
    pub indices: Vec<u32>,
    /// Cloud points (indices into the cloud) in no meshed cell, drawn as discs.
    pub edge_points: Vec<u32>,
}

impl MeshLevel {
    /// Triangles plus edge points: what the rasteriser pays for.
    pub fn primitives(&self) -> usize {
        self.indices.len() / 3 + self.edge_points.len()
    }
}

/// Builds the mesh of `cloud` (whose points came from `grid`; `point_of_pixel` is
/// [`PixelGrid::point_of_pixel`]) at `stride` (≥ 1). See the module for which cells are meshed.
pub fn build_level(
    cloud: &PointCloud,
    grid: &PixelGrid,
    point_of_pixel: &[Option<u32>],
    stride: u32,
) -> MeshLevel {
    let (w, h) = (grid.width as usize, grid.height as usize);
    let s = stride.max(1) as usize;
    let mut level = MeshLevel {
        stride: s as u32,
        ..MeshLevel::default()
    };
    if w == 0 || h == 0 || point_of_pixel.len() < w * h {
        level.edge_points = (0..cloud.len() as u32).collect();
        return level;
    }
    // Cells: cell (i, j) spans nodes (i s, j s) to ((i + 1) s, (j + 1) s), all within the image.
    let (cells_x, cells_y) = ((w - 1) / s, (h - 1) / s);
    let nodes_x = cells_x + 1;
    let mut node_vertex = vec![u32::MAX; nodes_x * (cells_y + 1)];
    let mut meshed = vec![false; cells_x * cells_y];
    let depth_of = |x: usize, y: usize| -> Option<f32> {
        let p = point_of_pixel[y * w + x]? as usize;
        let z = cloud.positions_in_camera.get(p)?[2];
        (z > 0.0 && z.is_finite()).then_some(z)
    };
    for j in 0..cells_y {
        for i in 0..cells_x {
            let (x0, y0) = (i * s, j * s);
            let mut range = Some((f32::INFINITY, 0.0f32));
            'cell: for y in y0..=y0 + s {
                for x in x0..=x0 + s {
                    match (depth_of(x, y), range) {
                        (Some(z), Some((lo, hi))) => range = Some((lo.min(z), hi.max(z))),
                        _ => {
                            range = None;
                            break 'cell;
                        }
                    }
                }
            }
            let Some((near_m, far_m)) = range else {
                continue;
            };
            if far_m - near_m > DEPTH_BREAK_PER_PX * s as f32 * near_m {
                continue;
            }
            meshed[j * cells_x + i] = true;
            let mut corner = |ni: usize, nj: usize| -> u32 {
                let slot = &mut node_vertex[nj * nodes_x + ni];
                if *slot == u32::MAX {
                    let (x, y) = (ni * s, nj * s);
                    // Every pixel of a meshed cell has its point (checked above).
                    let p = point_of_pixel[y * w + x].unwrap_or(0) as usize;
                    let position = cloud
                        .positions_in_camera
                        .get(p)
                        .copied()
                        .unwrap_or([0.0; 3]);
                    *slot = level.vertices.len() as u32;
                    level.vertices.push(MeshVertex {
                        position,
                        uv: [(x as f32 + 0.5) / w as f32, (y as f32 + 0.5) / h as f32],
                    });
                }
                *slot
            };
            let (a, b) = (corner(i, j), corner(i + 1, j));
            let (c, d) = (corner(i, j + 1), corner(i + 1, j + 1));
            level.indices.extend_from_slice(&[a, c, b, b, c, d]);
        }
    }
    // A pixel is covered by the cell it lies in (the last cell of a row or column also covers its
    // far nodes); every other pixel with a point is an edge point.
    for y in 0..h {
        for x in 0..w {
            let Some(p) = point_of_pixel[y * w + x] else {
                continue;
            };
            let (i, j) = (
                (x / s).min(cells_x.max(1) - 1),
                (y / s).min(cells_y.max(1) - 1),
            );
            let inside = cells_x > 0 && cells_y > 0 && x <= (i + 1) * s && y <= (j + 1) * s;
            if !(inside && meshed[j * cells_x + i]) {
                level.edge_points.push(p);
            }
        }
    }
    level
}

/// The cloud's pixel colours as an RGBA8 image of the grid (pixels without a point black).
pub fn color_texels(cloud: &PointCloud, grid: &PixelGrid) -> Vec<u8> {
    let mut texels = vec![0u8; grid.width as usize * grid.height as usize * 4];
    for (chunk, alpha) in texels.chunks_exact_mut(4).zip(std::iter::repeat(255)) {
        chunk[3] = alpha;
    }
    for (point, &pixel) in grid.pixel_of_point.iter().enumerate() {
        let (Some(texel), Some(c)) = (
            texels.get_mut(pixel as usize * 4..pixel as usize * 4 + 3),
            cloud.colors.get(point),
        ) else {
            continue;
        };
        texel.copy_from_slice(c);
    }
    texels
}

/// One level on the GPU.
pub struct GpuMeshLevel {
    pub stride: u32,
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    pub triangles: u32,
    /// The edge points as discs, expanded for a plain triangle list (`None` when there are none).
    edge_points: Option<wgpu::Buffer>,
    pub edge_count: u32,
}

impl GpuMeshLevel {
    /// Triangles plus edge points.
    pub fn primitives(&self) -> u32 {
        self.triangles + self.edge_count
    }
}

/// A cloud's mesh levels and colour texture on the GPU.
pub struct GpuDepthMesh {
    bind_group: wgpu::BindGroup,
    /// Finest first ([`MESH_STRIDES`]).
    pub levels: Vec<GpuMeshLevel>,
}

/// The pipeline that draws [`GpuDepthMesh`]es into a view target.
pub struct DepthMeshRenderer {
    pipeline: wgpu::RenderPipeline,
    texture_layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
}

impl DepthMeshRenderer {
    pub fn new(device: &wgpu::Device, frame_layout: &wgpu::BindGroupLayout) -> Self {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("depth_mesh.wgsl"),
            source: wgpu::ShaderSource::Wgsl(super::shader::DEPTH_MESH.into()),
        });
        let texture_layout = super::texture_sampler_layout(device, "depth_mesh_texture");
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("depth_mesh"),
            bind_group_layouts: &[Some(frame_layout), Some(&texture_layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("depth_mesh"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: &[Some(MeshVertex::layout())],
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: Some(super::depth_stencil_state()),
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
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("depth_mesh_nearest"),
            mag_filter: wgpu::FilterMode::Nearest,
            min_filter: wgpu::FilterMode::Nearest,
            ..Default::default()
        });
        Self {
            pipeline,
            texture_layout,
            sampler,
        }
    }

    /// Builds and uploads `cloud`'s mesh levels, or `None` when it has no pixel grid or its
    /// image exceeds the device's texture limit (it is then drawn as discs).
    pub fn upload(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        cloud: &PointCloud,
        radius_per_depth: f32,
    ) -> Option<GpuDepthMesh> {
        let grid = cloud.pixels.as_ref()?;
        let max_px = device.limits().max_texture_dimension_2d;
        if grid.width == 0 || grid.height == 0 || grid.width > max_px || grid.height > max_px {
            return None;
        }
        let texture = device.create_texture_with_data(
            queue,
            &wgpu::TextureDescriptor {
                label: Some("depth_mesh_colors"),
                size: wgpu::Extent3d {
                    width: grid.width,
                    height: grid.height,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: wgpu::TextureFormat::Rgba8UnormSrgb,
                usage: wgpu::TextureUsages::TEXTURE_BINDING,
                view_formats: &[],
            },
            wgpu::util::TextureDataOrder::LayerMajor,
            &color_texels(cloud, grid),
        );
        let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("depth_mesh_texture"),
            layout: &self.texture_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(&view),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::Sampler(&self.sampler),
                },
            ],
        });
        let point_of_pixel = grid.point_of_pixel();
        let max_buffer_bytes = device.limits().max_buffer_size;
        let levels = MESH_STRIDES
            .iter()
            .map(|&stride| build_level(cloud, grid, &point_of_pixel, stride))
            .filter(|level| {
                // A level past the buffer limit is left out (wgpu would panic).
                let bytes = std::mem::size_of_val(level.vertices.as_slice())
                    .max(4 * level.indices.len())
                    .max(3 * std::mem::size_of::<PointInstance>() * level.edge_points.len());
                (bytes as u64) <= max_buffer_bytes
            })
            .map(|level| upload_level(device, cloud, &level, radius_per_depth))
            .collect::<Vec<_>>();
        (!levels.is_empty()).then_some(GpuDepthMesh { bind_group, levels })
    }

    /// Records the draw of `mesh`'s triangles at `level` (its edge points are drawn by the
    /// point pipeline, [`GpuDepthMesh::edge_points`]); the frame uniforms are bound at group 0.
    pub fn draw(&self, pass: &mut wgpu::RenderPass<'_>, mesh: &GpuDepthMesh, level: usize) {
        let Some(level) = mesh.levels.get(level) else {
            return;
        };
        if level.triangles == 0 {
            return;
        }
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(1, &mesh.bind_group, &[]);
        pass.set_vertex_buffer(0, level.vertices.slice(..));
        pass.set_index_buffer(level.indices.slice(..), wgpu::IndexFormat::Uint32);
        pass.draw_indexed(0..3 * level.triangles, 0, 0..1);
    }
}

impl GpuDepthMesh {
    /// Level `level`'s edge points (expanded disc triangles) and their count, if it has any.
    pub fn edge_points(&self, level: usize) -> Option<(&wgpu::Buffer, u32)> {
        let level = self.levels.get(level)?;
        Some((level.edge_points.as_ref()?, level.edge_count))
    }
}

fn upload_level(
    device: &wgpu::Device,
    cloud: &PointCloud,
    level: &MeshLevel,
    radius_per_depth: f32,
) -> GpuMeshLevel {
    // wgpu buffers may not be empty: a level without triangles keeps a dummy.
    let vertices: &[MeshVertex] = if level.vertices.is_empty() {
        &[MeshVertex {
            position: [0.0; 3],
            uv: [0.0; 2],
        }]
    } else {
        &level.vertices
    };
    let indices: &[u32] = if level.indices.is_empty() {
        &[0, 0, 0]
    } else {
        &level.indices
    };
    let edge = build_point_instances_at(cloud, &level.edge_points, radius_per_depth);
    GpuMeshLevel {
        stride: level.stride,
        vertices: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("depth_mesh_vertices"),
            contents: bytemuck::cast_slice(vertices),
            usage: wgpu::BufferUsages::VERTEX,
        }),
        indices: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("depth_mesh_indices"),
            contents: bytemuck::cast_slice(indices),
            usage: wgpu::BufferUsages::INDEX,
        }),
        triangles: (level.indices.len() / 3) as u32,
        edge_points: (!edge.is_empty()).then(|| {
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("depth_mesh_edge_points"),
                contents: bytemuck::cast_slice(&expand_for_triangle_list(&edge)),
                usage: wgpu::BufferUsages::VERTEX,
            })
        }),
        edge_count: edge.len() as u32,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `w × h` depth cloud of a plane at 1 m, with the pixels in `holes` missing and those in
    /// `raised` 20 cm nearer (an object).
    fn grid_cloud(w: u32, h: u32, holes: &[(u32, u32)], raised: &[(u32, u32)]) -> PointCloud {
        let mut cloud = PointCloud::default();
        let mut pixel_of_point = Vec::new();
        for y in 0..h {
            for x in 0..w {
                if holes.contains(&(x, y)) {
                    continue;
                }
                let z = if raised.contains(&(x, y)) { 0.8 } else { 1.0 };
                cloud
                    .positions_in_camera
                    .push([x as f32 * 0.002, y as f32 * 0.002, z]);
                cloud.colors.push([x as u8, y as u8, 9]);
                pixel_of_point.push(y * w + x);
            }
        }
        cloud.pixels = Some(PixelGrid {
            width: w,
            height: h,
            pixel_of_point,
        });
        cloud
    }

    fn level(cloud: &PointCloud, stride: u32) -> MeshLevel {
        let grid = cloud.pixels.as_ref().unwrap();
        build_level(cloud, grid, &grid.point_of_pixel(), stride)
    }

    #[test]
    fn a_continuous_grid_is_all_mesh_with_two_triangles_per_cell() {
        // 9 × 7 at stride 2: 4 × 3 cells, every pixel inside one.
        let cloud = grid_cloud(9, 7, &[], &[]);
        let l = level(&cloud, 2);
        assert_eq!(l.indices.len() / 3, 2 * 4 * 3);
        assert_eq!(l.vertices.len(), 5 * 4);
        assert!(l.edge_points.is_empty(), "{:?}", l.edge_points);
        assert_eq!(l.primitives(), 24);
        // Corner vertices sit at their pixel centres, in the image's 0..1 coordinates.
        let first = l.vertices[0];
        assert_eq!(first.uv, [0.5 / 9.0, 0.5 / 7.0]);
        assert_eq!(first.position, cloud.positions_in_camera[0]);
        // 10 × 7 at stride 3: 3 × 2 cells up to x = 9, y = 6; nothing left over.
        let l = level(&grid_cloud(10, 7, &[], &[]), 3);
        assert_eq!((l.indices.len() / 3, l.edge_points.len()), (12, 0));
        // 10 × 8 at stride 3: row y = 7 lies past the last cell: its 10 pixels are edge points.
        let l = level(&grid_cloud(10, 8, &[], &[]), 3);
        assert_eq!((l.indices.len() / 3, l.edge_points.len()), (12, 10));
    }

    #[test]
    fn cells_across_a_hole_or_a_depth_break_are_drawn_as_their_points() {
        // A hole at (4, 4) and an object at (1, 1): stride 2 on 9 × 9 (4 × 4 cells).
        let cloud = grid_cloud(9, 9, &[(4, 4)], &[(1, 1)]);
        let l = level(&cloud, 2);
        // (4, 4) is a node of four cells; (1, 1) is inside cell (0, 0).
        let meshed_cells = l.indices.len() / 6;
        assert_eq!(meshed_cells, 16 - 4 - 1);
        let grid = cloud.pixels.as_ref().unwrap();
        let edge_pixels: Vec<u32> = l
            .edge_points
            .iter()
            .map(|&p| grid.pixel_of_point[p as usize])
            .collect();
        // A cell owns the pixels from its first node up to (not including) the next; so the
        // edge points are cell (0, 0)'s pixels (x, y < 2) and those of the four cells around the
        // hole (2 ≤ x, y < 6), the hole itself having none.
        let expected: Vec<u32> = (0..9u32)
            .flat_map(|y| (0..9u32).map(move |x| (x, y)))
            .filter(|&(x, y)| (x < 2 && y < 2) || ((2..6).contains(&x) && (2..6).contains(&y)))
            .filter(|&p| p != (4, 4))
            .map(|(x, y)| y * 9 + x)
            .collect();
        assert_eq!(edge_pixels, expected);
    }

    #[test]
    fn texels_carry_each_pixels_colour() {
        let cloud = grid_cloud(3, 2, &[(1, 0)], &[]);
        let texels = color_texels(&cloud, cloud.pixels.as_ref().unwrap());
        assert_eq!(&texels[0..4], &[0, 0, 9, 255]);
        assert_eq!(&texels[4..8], &[0, 0, 0, 255], "no point: black");
        assert_eq!(&texels[5 * 4..6 * 4], &[2, 1, 9, 255]);
    }
}

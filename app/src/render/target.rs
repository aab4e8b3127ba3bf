//! The offscreen colour + depth target a 3D view is rendered into.

/// Colour format of the offscreen target: linear values, sRGB-encoded storage.
pub const VIEW_COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
/// Depth format (reverse-Z: cleared to 0, nearer is larger).
pub const VIEW_DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// Largest width or height of an offscreen target, pixels.
pub const MAX_TARGET_SIDE_PX: u32 = 2048;

/// Clamps a requested size to `1..=MAX_TARGET_SIDE_PX` per side, keeping the aspect ratio.
pub fn clamp_target_size(size_px: [u32; 2]) -> [u32; 2] {
    let [w, h] = [size_px[0].max(1), size_px[1].max(1)];
    let longest = w.max(h);
    if longest <= MAX_TARGET_SIDE_PX {
        return [w, h];
    }
    let scale = MAX_TARGET_SIDE_PX as f64 / longest as f64;
    [
        ((w as f64 * scale).round() as u32).clamp(1, MAX_TARGET_SIDE_PX),
        ((h as f64 * scale).round() as u32).clamp(1, MAX_TARGET_SIDE_PX),
    ]
}

/// Offscreen colour and depth textures of one size.
pub struct ViewTarget {
    pub color: wgpu::Texture,
    pub color_view: wgpu::TextureView,
    pub depth_view: wgpu::TextureView,
    pub size_px: [u32; 2],
}

impl ViewTarget {
    /// Creates a target of `size_px` (clamped with [`clamp_target_size`]).
    pub fn new(device: &wgpu::Device, size_px: [u32; 2]) -> Self {
        let size_px = clamp_target_size(size_px);
        let extent = wgpu::Extent3d {
            width: size_px[0],
            height: size_px[1],
            depth_or_array_layers: 1,
        };
        let color = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("view_target_color"),
            size: extent,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: VIEW_COLOR_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT
                | wgpu::TextureUsages::TEXTURE_BINDING
                | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let depth = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("view_target_depth"),
            size: extent,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: VIEW_DEPTH_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            view_formats: &[],
        });
        let color_view = color.create_view(&wgpu::TextureViewDescriptor::default());
        let depth_view = depth.create_view(&wgpu::TextureViewDescriptor::default());
        Self {
            color,
            color_view,
            depth_view,
            size_px,
        }
    }

    /// Whether this target already has the (clamped) size `size_px`.
    pub fn matches(&self, size_px: [u32; 2]) -> bool {
        self.size_px == clamp_target_size(size_px)
    }

    /// Width / height.
    pub fn aspect(&self) -> f32 {
        self.size_px[0] as f32 / self.size_px[1].max(1) as f32
    }

    /// Copies the colour texture back to the CPU as tightly packed sRGB RGBA8 rows.
    /// Blocks until the GPU is done (native only; tests and benchmarks).
    pub fn read_color_rgba8(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
    ) -> anyhow::Result<Vec<u8>> {
        read_texture_rgba8(device, queue, &self.color, self.size_px)
    }
}

/// Copies a 4-bytes-per-texel 2D texture (with `COPY_SRC`) of `size_px` back to the CPU as
/// tightly packed rows. Blocks until the GPU is done (native only; tests and benchmarks).
pub fn read_texture_rgba8(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    texture: &wgpu::Texture,
    size_px: [u32; 2],
) -> anyhow::Result<Vec<u8>> {
    let [w, h] = size_px;
    let unpadded_row = w * 4;
    let padded_row = unpadded_row.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
        * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
    let buffer = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("view_target_readback"),
        size: padded_row as u64 * h as u64,
        usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
        mapped_at_creation: false,
    });
    let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
        label: Some("view_target_readback"),
    });
    encoder.copy_texture_to_buffer(
        wgpu::TexelCopyTextureInfo {
            texture,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        wgpu::TexelCopyBufferInfo {
            buffer: &buffer,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(padded_row),
                rows_per_image: Some(h),
            },
        },
        wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        },
    );
    queue.submit([encoder.finish()]);
    let (sender, receiver) = std::sync::mpsc::channel();
    buffer.map_async(wgpu::MapMode::Read, .., move |result| {
        let _ = sender.send(result);
    });
    device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|err| {
            anyhow::anyhow!("waiting for the GPU to read back the view target failed: {err}")
        })?;
    receiver
        .recv()
        .map_err(|_| anyhow::anyhow!("the view target readback was dropped"))?
        .map_err(|err| anyhow::anyhow!("mapping the view target readback buffer failed: {err}"))?;
    let mut pixels = Vec::with_capacity((unpadded_row * h) as usize);
    {
        let mapped = buffer
            .get_mapped_range(..)
            .map_err(|err| anyhow::anyhow!("reading the mapped view target failed: {err:?}"))?;
        for row in mapped.chunks_exact(padded_row as usize) {
            pixels.extend_from_slice(&row[..unpadded_row as usize]);
        }
    }
    buffer.unmap();
    Ok(pixels)
}

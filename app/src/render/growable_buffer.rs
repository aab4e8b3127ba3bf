//! [`GrowableVertexBuffer`]: a vertex buffer rewritten every frame that grows to the next power
//! of two when the data outgrows it. Holds the per-frame instances of the line and mesh pipelines.

/// A vertex buffer that grows (to the next power of two) when the data outgrows it.
pub struct GrowableVertexBuffer {
    label: &'static str,
    buffer: Option<wgpu::Buffer>,
    capacity_bytes: u64,
}

impl GrowableVertexBuffer {
    /// An empty buffer; `label` names the GPU buffer once one is created.
    pub fn new(label: &'static str) -> Self {
        Self {
            label,
            buffer: None,
            capacity_bytes: 0,
        }
    }

    /// Writes `bytes` (non-empty, multiple of 4) and returns the buffer holding them.
    pub fn write(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        bytes: &[u8],
    ) -> Option<&wgpu::Buffer> {
        if bytes.is_empty() {
            return None;
        }
        let needed = bytes.len() as u64;
        if self.buffer.is_none() || needed > self.capacity_bytes {
            let capacity = needed.next_power_of_two().max(1024);
            self.buffer = Some(device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(self.label),
                size: capacity,
                usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }));
            self.capacity_bytes = capacity;
        }
        let buffer = self.buffer.as_ref()?;
        queue.write_buffer(buffer, 0, bytes);
        Some(buffer)
    }
}

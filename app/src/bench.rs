//! Headless benchmark of the 3D view renderer (`lilac-studio --bench-view POINTS`).

use std::fmt;
#[cfg(not(target_arch = "wasm32"))]
use std::sync::Arc;

use lilac_core::geometry::PointCloud;

#[cfg(not(target_arch = "wasm32"))]
use crate::render::{
    point_cloud::DiscGeometry, LineStrip, OrbitCamera, OutputConfig, ViewRenderer, ViewScene,
    SOFTWARE_POINT_BUDGET,
};

/// Offscreen viewport the benchmark renders into, pixels.
pub const BENCH_VIEWPORT_PX: [u32; 2] = [960, 720];

/// Frame-time statistics of one benchmark configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct ViewBenchRun {
    /// Points drawn per frame (all of them, or the level-of-detail budget).
    pub points_drawn: u32,
    /// Whether the renderer chose one-pixel point primitives over discs.
    pub as_pixels: bool,
    /// Whether discs came from the expanded (non-instanced) buffer.
    pub expanded: bool,
    /// The depth mesh's stride and triangles when the cloud was drawn as one (software
    /// rasterisers; `points_drawn` then counts its edge points).
    pub mesh_stride: Option<u32>,
    pub mesh_triangles: u32,
    /// The first frame, which includes the point cloud upload.
    pub first_frame_ms: f64,
    /// Statistics over the remaining frames (all frames when only one was rendered).
    pub mean_ms: f64,
    pub p50_ms: f64,
    pub p95_ms: f64,
    pub min_ms: f64,
    /// Process CPU time (all threads, incl. a software rasteriser's) per frame; Linux only.
    pub cpu_ms_per_frame: Option<f64>,
}

/// Result of [`run_view_bench`]: all points, and (on CPU adapters) the app's default budget.
#[derive(Clone, Debug, PartialEq)]
pub struct ViewBenchReport {
    pub adapter: String,
    pub backend: String,
    pub device_type: String,
    pub points: usize,
    pub frames: usize,
    pub viewport_px: [u32; 2],
    pub runs: Vec<ViewBenchRun>,
}

impl fmt::Display for ViewBenchReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "3D view benchmark on {} ({}, {})",
            self.adapter, self.backend, self.device_type
        )?;
        write!(
            f,
            "  {} points, {} frames at {}x{} px",
            self.points, self.frames, self.viewport_px[0], self.viewport_px[1]
        )?;
        for run in &self.runs {
            write!(
                f,
                "\n  drawing {} points as {}: first frame (with upload) {:.2} ms; mean {:.2} ms, p50 {:.2} ms, p95 {:.2} ms, min {:.2} ms",
                run.points_drawn,
                match (run.mesh_stride, run.as_pixels, run.expanded) {
                    (Some(stride), _, _) => format!(
                        "discs (expanded) around a depth mesh of stride {stride} ({} triangles)",
                        run.mesh_triangles
                    ),
                    (None, true, _) => "pixels".into(),
                    (None, false, true) => "discs (expanded)".into(),
                    (None, false, false) => "discs (instanced)".into(),
                },
                run.first_frame_ms,
                run.mean_ms,
                run.p50_ms,
                run.p95_ms,
                run.min_ms
            )?;
            if let Some(cpu_ms) = run.cpu_ms_per_frame {
                write!(f, "; process CPU {cpu_ms:.1} ms/frame")?;
            }
        }
        Ok(())
    }
}

/// A synthetic depth-camera cloud: `points` pixels of a 640-wide image (480 rows for 307,200)
/// seeing a tilted table plane with a spherical bump, coloured by a smooth gradient, with its
/// pixel grid (so software rasterisers draw it as a depth mesh).
pub fn synthetic_point_cloud(points: usize) -> PointCloud {
    const WIDTH: usize = 640;
    let height = points.div_ceil(WIDTH).max(1);
    let camera = lilac_core::camera::PinholeCamera::centred(WIDTH as u32, height as u32, 525.0);
    let mut cloud = PointCloud {
        positions_in_camera: Vec::with_capacity(points),
        colors: Vec::with_capacity(points),
        pixels: Some(lilac_core::geometry::PixelGrid {
            width: WIDTH as u32,
            height: height as u32,
            pixel_of_point: (0..points as u32).collect(),
        }),
    };
    for i in 0..points {
        let (x, y) = ((i % WIDTH) as f64, (i / WIDTH) as f64);
        let v = y / height as f64;
        let u = x / WIDTH as f64;
        // Plane receding with image height, plus a bump in the middle.
        let bump = (-(((u - 0.5) * 4.0).powi(2) + ((v - 0.6) * 4.0).powi(2))).exp();
        let depth_m = 1.6 - 0.6 * v - 0.15 * bump;
        let p = camera.unproject([x, y], depth_m);
        cloud
            .positions_in_camera
            .push([p[0] as f32, p[1] as f32, p[2] as f32]);
        cloud.colors.push([
            (255.0 * u) as u8,
            (255.0 * (1.0 - v)) as u8,
            (80.0 + 175.0 * bump) as u8,
        ]);
    }
    cloud
}

/// Renders `frames` frames of a `points`-point cloud (plus frustum and axes lines) with a slowly
/// orbiting camera into an offscreen target, waiting for the GPU after every frame. Runs once
/// drawing every point and, on CPU adapters, once more with [`SOFTWARE_POINT_BUDGET`] (what the
/// app draws there).
#[cfg(not(target_arch = "wasm32"))]
pub fn run_view_bench(points: usize, frames: usize) -> anyhow::Result<ViewBenchReport> {
    anyhow::ensure!(points > 0, "--bench-view needs at least one point");
    anyhow::ensure!(frames > 0, "--frames must be at least 1");
    let gpu = HeadlessGpu::new()?;
    let cloud = Arc::new(synthetic_point_cloud(points));
    let height = points.div_ceil(640).max(1) as u32;
    let intrinsics = lilac_core::camera::PinholeCamera::centred(640, height, 525.0);
    let mut lines: Vec<LineStrip> =
        crate::view3d::frustum_lines(&intrinsics, crate::view3d::FRUSTUM_DEPTH_M);
    lines.extend(crate::view3d::axes_lines(0.1));
    // As the app draws on this adapter; on a CPU adapter also its budget, and for comparison
    // the instanced discs that GPUs get.
    let cpu = gpu.adapter_info.device_type == wgpu::DeviceType::Cpu;
    let app_geometry = DiscGeometry::for_adapter(&gpu.adapter_info);
    // (budget, disc geometry, with the pixel grid): as the app draws it, then on a CPU adapter
    // its budget and, for comparison, the discs alone (no mesh) and instanced as on GPUs.
    let mut configs = vec![(points, app_geometry, true)];
    if cpu && SOFTWARE_POINT_BUDGET < points {
        configs.push((SOFTWARE_POINT_BUDGET, app_geometry, true));
    }
    if cpu {
        configs.push((points, app_geometry, false));
        if SOFTWARE_POINT_BUDGET < points {
            configs.push((SOFTWARE_POINT_BUDGET, app_geometry, false));
        }
        configs.push((points, DiscGeometry::Instanced, false));
    }
    let without_grid = Arc::new(PointCloud {
        pixels: None,
        ..(*cloud).clone()
    });
    let mut runs = Vec::new();
    for (budget, geometry, grid) in configs {
        let cloud = if grid { &cloud } else { &without_grid };
        let scene = ViewScene {
            point_cloud: Some((1, Arc::clone(cloud))),
            lines: lines.clone(),
            point_budget: Some(budget),
            ..ViewScene::default()
        };
        runs.push(bench_run(&gpu, &scene, frames, geometry)?);
    }
    Ok(ViewBenchReport {
        adapter: gpu.adapter_info.name.clone(),
        backend: format!("{:?}", gpu.adapter_info.backend),
        device_type: format!("{:?}", gpu.adapter_info.device_type),
        points,
        frames,
        viewport_px: BENCH_VIEWPORT_PX,
        runs,
    })
}

#[cfg(not(target_arch = "wasm32"))]
fn bench_run(
    gpu: &HeadlessGpu,
    scene: &ViewScene,
    frames: usize,
    geometry: DiscGeometry,
) -> anyhow::Result<ViewBenchRun> {
    let mut renderer = ViewRenderer::new(
        &gpu.device,
        OutputConfig::new(wgpu::TextureFormat::Rgba8Unorm),
    );
    renderer.set_disc_geometry(geometry);
    let base_camera = match &scene.point_cloud {
        Some((_, cloud)) => OrbitCamera::framing_point_cloud(cloud),
        None => OrbitCamera::default(),
    };
    let mut frame_ms = Vec::with_capacity(frames);
    let mut cpu_start_ms = None;
    for frame in 0..frames {
        if frame == 1 {
            cpu_start_ms = process_cpu_time_ms();
        }
        let camera = OrbitCamera {
            yaw: base_camera.yaw + 0.01 * frame as f32,
            ..base_camera
        };
        let start = web_time::Instant::now();
        let mut encoder = gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("bench"),
            });
        renderer.render_view(
            &gpu.device,
            &gpu.queue,
            &mut encoder,
            0,
            BENCH_VIEWPORT_PX,
            1.0,
            &camera,
            scene,
        );
        gpu.queue.submit([encoder.finish()]);
        gpu.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|err| anyhow::anyhow!("waiting for the GPU failed: {err}"))?;
        frame_ms.push(start.elapsed().as_secs_f64() * 1e3);
    }
    let cpu_ms_per_frame = match (cpu_start_ms, process_cpu_time_ms()) {
        (Some(start), Some(end)) if frames > 1 => Some((end - start) / (frames - 1) as f64),
        _ => None,
    };
    let first_frame_ms = frame_ms[0];
    let mut steady: Vec<f64> = if frame_ms.len() > 1 {
        frame_ms[1..].to_vec()
    } else {
        frame_ms.clone()
    };
    steady.sort_by(f64::total_cmp);
    let percentile = |q: f64| lilac_core::stats::percentile_nearest_rank_sorted(&steady, q);
    let stats = renderer.last_stats();
    Ok(ViewBenchRun {
        points_drawn: stats.points_drawn,
        as_pixels: stats.points_as_pixels,
        expanded: stats.points_expanded,
        mesh_stride: stats.mesh_stride,
        mesh_triangles: stats.mesh_triangles,
        first_frame_ms,
        mean_ms: steady.iter().sum::<f64>() / steady.len() as f64,
        p50_ms: percentile(0.5),
        p95_ms: percentile(0.95),
        min_ms: steady[0],
        cpu_ms_per_frame,
    })
}

/// User + system CPU time of this process (all threads) from `/proc/self/stat`, in ms
/// (assumes the usual 100 clock ticks per second); `None` where unavailable.
#[cfg(not(target_arch = "wasm32"))]
fn process_cpu_time_ms() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = stat.get(stat.rfind(')')? + 2..)?;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    Some((utime + stime) * 10.0)
}

/// The web build cannot block on the GPU; the benchmark is native only.
#[cfg(target_arch = "wasm32")]
pub fn run_view_bench(_points: usize, _frames: usize) -> anyhow::Result<ViewBenchReport> {
    anyhow::bail!("the 3D view benchmark runs only in the native build")
}

/// A wgpu device without a window (any adapter, e.g. lavapipe), limited to WebGL2 limits so
/// headless runs also catch what the web build could not do.
#[cfg(not(target_arch = "wasm32"))]
pub struct HeadlessGpu {
    pub adapter_info: wgpu::AdapterInfo,
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
}

#[cfg(not(target_arch = "wasm32"))]
impl HeadlessGpu {
    pub fn new() -> anyhow::Result<Self> {
        // Primary backends first (Vulkan incl. lavapipe, Metal, DX12): probing GL without a
        // display only prints noise. `WGPU_BACKEND` overrides.
        let request = |backends: wgpu::Backends| {
            let descriptor = wgpu::InstanceDescriptor {
                backends,
                ..wgpu::InstanceDescriptor::new_without_display_handle()
            };
            let instance = wgpu::Instance::new(descriptor.with_env());
            block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default())).or_else(
                |_| {
                    block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
                        force_fallback_adapter: true,
                        ..Default::default()
                    }))
                },
            )
        };
        let adapter = request(wgpu::Backends::PRIMARY)
            .or_else(|_| request(wgpu::Backends::all()))
            .map_err(|err| {
                anyhow::anyhow!(
                    "no GPU adapter found ({err}); on Linux without a GPU install a software Vulkan driver \
                     (e.g. `apt-get install mesa-vulkan-drivers` for lavapipe)"
                )
            })?;
        let (device, queue) = block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("lilac headless"),
            required_limits:
                wgpu::Limits::downlevel_webgl2_defaults().using_resolution(adapter.limits()),
            ..Default::default()
        }))
        .map_err(|err| {
            anyhow::anyhow!(
                "cannot create a device on {}: {err}",
                adapter.get_info().name
            )
        })?;
        Ok(Self {
            adapter_info: adapter.get_info(),
            device,
            queue,
        })
    }
}

/// Polls a future to completion on this thread (wgpu's native futures resolve without an executor).
#[cfg(not(target_arch = "wasm32"))]
fn block_on<F: std::future::Future>(future: F) -> F::Output {
    let mut future = std::pin::pin!(future);
    let mut context = std::task::Context::from_waker(std::task::Waker::noop());
    loop {
        if let std::task::Poll::Ready(output) = future.as_mut().poll(&mut context) {
            return output;
        }
        std::thread::yield_now();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn synthetic_cloud_has_the_requested_size_and_valid_depth() {
        let cloud = synthetic_point_cloud(640 * 480);
        assert_eq!(cloud.len(), 307_200);
        assert_eq!(cloud.colors.len(), cloud.len());
        assert!(cloud
            .positions_in_camera
            .iter()
            .all(|p| p[2] > 0.5 && p[2] < 2.0));
    }
}

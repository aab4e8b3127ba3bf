//! Temporary (H5): runs the 3D view benchmark and dumps one rendered frame as PPM.
fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let points = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(307_200);
    let frames = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(30);
    println!("{}", lilac_studio::bench::run_view_bench(points, frames)?);
    if std::env::var("H5_ONLY_BENCH").is_ok() { return Ok(()); }
    // Dump one frame.
    use lilac_studio::render::*;
    let gpu = lilac_studio::bench::HeadlessGpu::new()?;
    let mut r = ViewRenderer::new(&gpu.device, OutputConfig::new(wgpu::TextureFormat::Rgba8Unorm));
    let cloud = std::sync::Arc::new(lilac_studio::bench::synthetic_point_cloud(points));
    let camera = OrbitCamera::framing_point_cloud(&cloud);
    let mut lines = lilac_studio::view3d::frustum_lines(&lilac_core::camera::PinholeCamera::centred(640, 480, 525.0), 0.3);
    lines.extend(lilac_studio::view3d::axes_lines(0.1));
    let meshes = vec![MeshInstance::scaled(MeshShape::Cylinder, [[1.0,0.,0.,0.],[0.,0.,1.,0.],[0.,-1.,0.,0.],[0.2,0.3,1.0,1.0]], [0.1,0.1,0.3], [200,120,40,255]),
                      MeshInstance::scaled(MeshShape::Box, [[1.0,0.,0.,0.],[0.,1.,0.,0.],[0.,0.,1.,0.],[-0.2,0.2,1.0,1.0]], [0.15,0.1,0.2], [120,120,220,255])];
    let scene = ViewScene { point_cloud: Some((1, cloud)), lines, meshes, ..Default::default() };
    for (i, cam) in [camera, OrbitCamera { yaw: 0.8, pitch: 0.5, ..camera }].iter().enumerate() {
        let mut enc = gpu.device.create_command_encoder(&Default::default());
        r.render_view(&gpu.device, &gpu.queue, &mut enc, 0, [640, 480], 1.0, cam, &scene);
        gpu.queue.submit([enc.finish()]);
        let px = r.view_target(0).unwrap().read_color_rgba8(&gpu.device, &gpu.queue)?;
        let mut out = format!("P6\n640 480\n255\n").into_bytes();
        for p in px.chunks_exact(4) { out.extend_from_slice(&p[..3]); }
        std::fs::write(format!("/tmp/h5_view{i}.ppm"), out)?;
    }
    Ok(())
}

//! Headless GPU tests: render a known scene offscreen, read the pixels back and check what
//! appears where. Needs any wgpu adapter (lavapipe in CI: `mesa-vulkan-drivers`).

use std::sync::Arc;

use lilac_core::geometry::PointCloud;

use super::*;
use crate::bench::HeadlessGpu;

const SIZE_PX: [u32; 2] = [160, 120];
const BACKGROUND: [u8; 4] = [10, 20, 30, 255];

fn identity_scaled(translation: [f32; 3], size: f32) -> [[f32; 4]; 4] {
    [
        [size, 0.0, 0.0, 0.0],
        [0.0, size, 0.0, 0.0],
        [0.0, 0.0, size, 0.0],
        [translation[0], translation[1], translation[2], 1.0],
    ]
}

/// A red square patch of points at z = 1 m around the optical axis.
fn red_patch() -> Arc<PointCloud> {
    let mut cloud = PointCloud::default();
    for i in 0..41 {
        for j in 0..41 {
            cloud
                .positions_in_camera
                .push([-0.1 + 0.005 * i as f32, -0.1 + 0.005 * j as f32, 1.0]);
            cloud.colors.push([255, 0, 0]);
        }
    }
    Arc::new(cloud)
}

fn test_camera() -> OrbitCamera {
    OrbitCamera {
        target: [0.0, 0.0, 1.0],
        distance: 1.5,
        yaw: 0.0,
        pitch: 0.0,
        fov_y: 50f32.to_radians(),
    }
}

fn test_scene() -> ViewScene {
    ViewScene {
        point_cloud: Some((7, red_patch())),
        lines: vec![LineStrip {
            points: vec![[-0.3, -0.25, 1.0], [0.3, -0.25, 1.0]],
            color: [255, 255, 0, 255],
            width_px: 3.0,
        }],
        meshes: vec![
            // Green box right of the patch.
            MeshInstance {
                shape: MeshShape::Box,
                world_from_model: identity_scaled([0.3, 0.0, 1.0], 0.1),
                color: [0, 255, 0, 255],
            },
            // Blue cylinder in front of the patch's lower-left quarter (depth test).
            MeshInstance {
                shape: MeshShape::Cylinder,
                world_from_model: identity_scaled([-0.05, 0.05, 0.8], 0.04),
                color: [0, 0, 255, 255],
            },
        ],
        background: BACKGROUND,
        point_min_radius_px: 0.75,
        point_budget: None,
    }
}

fn pixel_of(camera: &OrbitCamera, point: [f32; 3]) -> (usize, usize) {
    let ndc = camera
        .project_to_ndc(point, SIZE_PX[0] as f32 / SIZE_PX[1] as f32)
        .expect("point in front");
    let x = (ndc[0] + 1.0) * 0.5 * SIZE_PX[0] as f32;
    let y = (1.0 - ndc[1]) * 0.5 * SIZE_PX[1] as f32;
    (x as usize, y as usize)
}

fn rgba_at(pixels: &[u8], (x, y): (usize, usize)) -> [u8; 4] {
    let i = (y * SIZE_PX[0] as usize + x) * 4;
    [pixels[i], pixels[i + 1], pixels[i + 2], pixels[i + 3]]
}

fn render(gpu: &HeadlessGpu, renderer: &mut ViewRenderer, scene: &ViewScene) -> Vec<u8> {
    let mut encoder = gpu
        .device
        .create_command_encoder(&wgpu::CommandEncoderDescriptor::default());
    renderer.render_view(
        &gpu.device,
        &gpu.queue,
        &mut encoder,
        1,
        SIZE_PX,
        1.0,
        &test_camera(),
        scene,
    );
    gpu.queue.submit([encoder.finish()]);
    renderer
        .view_target(1)
        .unwrap()
        .read_color_rgba8(&gpu.device, &gpu.queue)
        .unwrap()
}

fn dominant_channel(c: [u8; 4]) -> usize {
    (0..3).max_by_key(|&k| c[k]).unwrap()
}

#[test]
fn renders_points_meshes_and_lines_with_depth() {
    let gpu = HeadlessGpu::new().expect("a wgpu adapter (install mesa-vulkan-drivers)");
    let mut renderer = ViewRenderer::new(
        &gpu.device,
        OutputConfig::new(wgpu::TextureFormat::Rgba8Unorm),
    );
    let scene = test_scene();
    let pixels = render(&gpu, &mut renderer, &scene);
    let camera = test_camera();

    // Background in the corners (sRGB round trip within 1).
    for corner in [(0, 0), (SIZE_PX[0] as usize - 1, SIZE_PX[1] as usize - 1)] {
        let c = rgba_at(&pixels, corner);
        for k in 0..3 {
            assert!(
                c[k].abs_diff(BACKGROUND[k]) <= 1,
                "corner {corner:?}: {c:?}"
            );
        }
    }
    // The point cloud's red where the patch is (upper right quarter: no cylinder there).
    let red = rgba_at(&pixels, pixel_of(&camera, [0.05, -0.05, 1.0]));
    assert!(red[0] > 240 && red[1] < 15 && red[2] < 15, "patch: {red:?}");
    // The box is shaded green.
    let green = rgba_at(&pixels, pixel_of(&camera, [0.3, 0.0, 0.95]));
    assert!(
        dominant_channel(green) == 1 && green[1] > 60 && green[0] < 10,
        "box: {green:?}"
    );
    // The cylinder in front hides the patch behind it.
    let blue = rgba_at(&pixels, pixel_of(&camera, [-0.05, 0.05, 0.78]));
    assert!(
        dominant_channel(blue) == 2 && blue[0] < 10,
        "cylinder over the patch: {blue:?}"
    );
    // The yellow line.
    let yellow = rgba_at(&pixels, pixel_of(&camera, [0.0, -0.25, 1.0]));
    assert!(
        yellow[0] > 240 && yellow[1] > 240 && yellow[2] < 15,
        "line: {yellow:?}"
    );
    // Between the patch and the box: background.
    let gap = rgba_at(&pixels, pixel_of(&camera, [0.18, 0.0, 1.0]));
    assert!(
        gap[0].abs_diff(BACKGROUND[0]) <= 1 && gap[2].abs_diff(BACKGROUND[2]) <= 1,
        "gap: {gap:?}"
    );
}

#[test]
fn point_cloud_uploads_once_per_id_and_target_follows_size() {
    let gpu = HeadlessGpu::new().expect("a wgpu adapter (install mesa-vulkan-drivers)");
    let mut renderer = ViewRenderer::new(
        &gpu.device,
        OutputConfig::new(wgpu::TextureFormat::Rgba8Unorm),
    );
    let mut scene = test_scene();
    for _ in 0..3 {
        render(&gpu, &mut renderer, &scene);
    }
    assert_eq!(renderer.point_cloud_uploads(), 1);
    scene.point_cloud = Some((8, red_patch()));
    render(&gpu, &mut renderer, &scene);
    assert_eq!(renderer.point_cloud_uploads(), 2);

    let mut encoder = gpu
        .device
        .create_command_encoder(&wgpu::CommandEncoderDescriptor::default());
    renderer.render_view(
        &gpu.device,
        &gpu.queue,
        &mut encoder,
        1,
        [5000, 2500],
        2.0,
        &test_camera(),
        &scene,
    );
    gpu.queue.submit([encoder.finish()]);
    assert_eq!(renderer.view_target(1).unwrap().size_px, [2048, 1024]);
}

#[test]
fn composite_draws_the_view_into_an_egui_like_pass() {
    let gpu = HeadlessGpu::new().expect("a wgpu adapter (install mesa-vulkan-drivers)");
    let output_format = wgpu::TextureFormat::Rgba8Unorm;
    let mut renderer = ViewRenderer::new(&gpu.device, OutputConfig::new(output_format));
    let scene = test_scene();
    render(&gpu, &mut renderer, &scene);

    // An "egui" framebuffer twice as wide; the view occupies its right half.
    let size = [SIZE_PX[0] * 2, SIZE_PX[1]];
    let output = gpu.device.create_texture(&wgpu::TextureDescriptor {
        label: Some("fake_egui_target"),
        size: wgpu::Extent3d {
            width: size[0],
            height: size[1],
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: output_format,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    });
    let output_view = output.create_view(&Default::default());
    let mut encoder = gpu
        .device
        .create_command_encoder(&wgpu::CommandEncoderDescriptor::default());
    {
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("fake_egui_pass"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &output_view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color::WHITE),
                    store: wgpu::StoreOp::Store,
                },
            })],
            ..Default::default()
        });
        pass.set_viewport(
            SIZE_PX[0] as f32,
            0.0,
            SIZE_PX[0] as f32,
            SIZE_PX[1] as f32,
            0.0,
            1.0,
        );
        renderer.paint_view(1, &mut pass);
    }
    gpu.queue.submit([encoder.finish()]);
    let pixels = target::read_texture_rgba8(&gpu.device, &gpu.queue, &output, size).unwrap();
    let at = |x: usize, y: usize| {
        let i = (y * size[0] as usize + x) * 4;
        [pixels[i], pixels[i + 1], pixels[i + 2]]
    };
    // Left half untouched (white); right half shows the view: background corner, red patch.
    assert_eq!(at(5, 5), [255, 255, 255]);
    let corner = at(SIZE_PX[0] as usize + 2, 2);
    assert!(
        corner
            .iter()
            .zip(BACKGROUND)
            .all(|(a, b)| a.abs_diff(b) <= 2),
        "composited background: {corner:?}"
    );
    let (px, py) = pixel_of(&test_camera(), [0.05, -0.05, 1.0]);
    let red = at(SIZE_PX[0] as usize + px, py);
    assert!(
        red[0] > 240 && red[1] < 15 && red[2] < 15,
        "composited patch: {red:?}"
    );
}

#[test]
fn point_budget_subsamples_with_larger_discs() {
    let gpu = HeadlessGpu::new().expect("a wgpu adapter (install mesa-vulkan-drivers)");
    let mut renderer = ViewRenderer::new(
        &gpu.device,
        OutputConfig::new(wgpu::TextureFormat::Rgba8Unorm),
    );
    let scene = ViewScene {
        point_budget: Some(200),
        ..test_scene()
    };
    let pixels = render(&gpu, &mut renderer, &scene);
    let stats = renderer.last_stats();
    // The finest complete level within 200 points: about 1/16 of 1681 points.
    assert_eq!(stats.points_total, 41 * 41);
    assert!((70..=200).contains(&stats.points_drawn), "{stats:?}");
    // The subsampled patch still covers its area: count red pixels inside it.
    let camera = test_camera();
    let (x0, y0) = pixel_of(&camera, [-0.08, -0.08, 1.0]);
    let (x1, y1) = pixel_of(&camera, [0.08, -0.01, 1.0]);
    let mut red = 0;
    let mut total = 0;
    for y in y0..y1 {
        for x in x0..x1 {
            let c = rgba_at(&pixels, (x, y));
            total += 1;
            red += usize::from(c[0] > 200 && c[1] < 30);
        }
    }
    assert!(
        red * 10 >= total * 9,
        "only {red} of {total} pixels red with {} of 1681 points",
        stats.points_drawn
    );
}

#[test]
fn dense_far_clouds_are_drawn_as_pixels_without_holes() {
    let gpu = HeadlessGpu::new().expect("a wgpu adapter (install mesa-vulkan-drivers)");
    let mut renderer = ViewRenderer::new(
        &gpu.device,
        OutputConfig::new(wgpu::TextureFormat::Rgba8Unorm),
    );
    let mut cloud = PointCloud::default();
    for i in 0..200 {
        for j in 0..200 {
            cloud
                .positions_in_camera
                .push([-0.1 + 0.001 * j as f32, -0.1 + 0.001 * i as f32, 1.0]);
            cloud.colors.push([0, 255, 0]);
        }
    }
    let scene = ViewScene {
        point_cloud: Some((3, Arc::new(cloud))),
        background: BACKGROUND,
        ..ViewScene::default()
    };
    let pixels = render(&gpu, &mut renderer, &scene);
    assert!(renderer.last_stats().points_as_pixels);
    let camera = test_camera();
    let (x0, y0) = pixel_of(&camera, [-0.09, -0.09, 1.0]);
    let (x1, y1) = pixel_of(&camera, [0.09, 0.09, 1.0]);
    for y in y0..y1 {
        for x in x0..x1 {
            let c = rgba_at(&pixels, (x, y));
            assert!(c[1] > 240 && c[0] < 15, "hole at ({x}, {y}): {c:?}");
        }
    }
}

#[test]
fn expanded_discs_draw_the_same_pixels_as_instanced_ones() {
    let gpu = HeadlessGpu::new().expect("a wgpu adapter (install mesa-vulkan-drivers)");
    // Points 3 cm apart (a few pixels), each its own colour, with the test scene's box and line.
    let mut cloud = PointCloud::default();
    for i in 0..15 {
        for j in 0..15 {
            cloud.positions_in_camera.push([
                -0.21 + 0.03 * j as f32,
                -0.21 + 0.03 * i as f32,
                1.0 + 0.01 * i as f32,
            ]);
            cloud
                .colors
                .push([40 + 14 * i as u8, 40 + 14 * j as u8, 200]);
        }
    }
    let mut scene = ViewScene {
        point_cloud: Some((11, Arc::new(cloud))),
        ..test_scene()
    };
    let mut images = Vec::new();
    for geometry in [
        point_cloud::DiscGeometry::Instanced,
        point_cloud::DiscGeometry::Expanded,
    ] {
        let mut renderer = ViewRenderer::new(
            &gpu.device,
            OutputConfig::new(wgpu::TextureFormat::Rgba8Unorm),
        );
        renderer.set_disc_geometry(geometry);
        for budget in [None, Some(60)] {
            scene.point_budget = budget;
            let pixels = render(&gpu, &mut renderer, &scene);
            let stats = renderer.last_stats();
            assert!(
                !stats.points_as_pixels,
                "the patch's discs are larger than a pixel"
            );
            assert_eq!(
                stats.points_expanded,
                geometry == point_cloud::DiscGeometry::Expanded
            );
            let drawn = pixels.chunks(4).filter(|c| *c != BACKGROUND).count();
            assert!(drawn > 500, "budget {budget:?}: only {drawn} pixels drawn");
            images.push((budget, stats.points_drawn, pixels));
        }
    }
    let (instanced, expanded) = images.split_at(2);
    for ((budget, drawn_i, a), (_, drawn_e, b)) in instanced.iter().zip(expanded) {
        assert_eq!(drawn_i, drawn_e, "budget {budget:?}");
        let differing = a.chunks(4).zip(b.chunks(4)).filter(|(p, q)| p != q).count();
        assert_eq!(differing, 0, "budget {budget:?}: {differing} pixels differ");
    }
}

#[test]
fn the_expanded_buffer_repeats_each_point_for_its_three_corners_in_order() {
    let points: Vec<point_cloud::PointInstance> = (0..5)
        .map(|i| point_cloud::PointInstance {
            position_radius: [i as f32, 0.0, 1.0, 0.01],
            color_linear: [i as u16, 0, 0, u16::MAX],
        })
        .collect();
    let expanded = point_cloud::expand_for_triangle_list(&points);
    assert_eq!(expanded.len(), 15);
    for (v, vertex) in expanded.iter().enumerate() {
        assert_eq!(*vertex, points[v / 3], "vertex {v}");
    }
}

#[test]
fn a_depth_cloud_is_drawn_as_a_mesh_with_its_own_colours_on_software_rasterisers() {
    use lilac_core::camera::PinholeCamera;
    use lilac_core::scene::{DepthMap, RgbImage};
    let gpu = HeadlessGpu::new().expect("a wgpu adapter (install mesa-vulkan-drivers)");
    // A 96 × 72 depth image of a slightly tilted plane at 1 m with a red box 20 cm nearer and a
    // hole; the plane coloured by a gradient.
    let (w, h) = (96u32, 72u32);
    let on_box = |x: u32, y: u32| (40..56).contains(&x) && (30..42).contains(&y);
    let depth = DepthMap {
        width: w,
        height: h,
        depth_m: (0..w * h)
            .map(|i| match (i % w, i / w) {
                (x, y) if on_box(x, y) => 0.8,
                (x, y) if (10..14).contains(&x) && (10..14).contains(&y) => 0.0,
                (_, y) => 1.0 + 0.001 * y as f32,
            })
            .collect(),
    };
    let rgb = RgbImage::from_fn(w, h, |x, y| {
        if on_box(x, y) {
            image::Rgb([250, 20, 20])
        } else {
            image::Rgb([20 + 2 * x as u8, 20 + 3 * y as u8, 200])
        }
    });
    let camera = PinholeCamera::centred(w, h, 100.0);
    let cloud = Arc::new(lilac_core::geometry::unproject(&depth, &rgb, &camera));
    let grid_less = Arc::new(PointCloud {
        pixels: None,
        ..(*cloud).clone()
    });
    let draw = |cloud: &Arc<PointCloud>, budget: Option<usize>| {
        let mut renderer = ViewRenderer::new(
            &gpu.device,
            OutputConfig::new(wgpu::TextureFormat::Rgba8Unorm),
        );
        renderer.set_disc_geometry(point_cloud::DiscGeometry::Expanded);
        let scene = ViewScene {
            point_cloud: Some((21, Arc::clone(cloud))),
            lines: Vec::new(),
            meshes: Vec::new(),
            point_budget: budget,
            ..test_scene()
        };
        let pixels = render(&gpu, &mut renderer, &scene);
        (pixels, renderer.last_stats())
    };
    let (mesh, mesh_stats) = draw(&cloud, None);
    assert_eq!(mesh_stats.mesh_stride, Some(2), "{mesh_stats:?}");
    assert!(mesh_stats.mesh_triangles > 2000, "{mesh_stats:?}");
    // The box's silhouette, the hole's rim and the last column and row are edge points.
    assert!(
        (100..1500).contains(&mesh_stats.points_drawn),
        "{mesh_stats:?}"
    );
    let (discs, disc_stats) = draw(&grid_less, None);
    assert_eq!(disc_stats.mesh_stride, None);
    assert_eq!(disc_stats.points_drawn as usize, cloud.len());
    // The same coverage, and where both drew, (nearly) the same colours: both show each
    // pixel's own colour.
    let drawn = |img: &[u8]| img.chunks(4).filter(|c| *c != BACKGROUND).count();
    let (drawn_mesh, drawn_discs) = (drawn(&mesh), drawn(&discs));
    assert!(
        drawn_mesh.abs_diff(drawn_discs) * 20 < drawn_discs,
        "mesh {drawn_mesh} vs discs {drawn_discs} pixels"
    );
    let both: Vec<(&[u8], &[u8])> = mesh
        .chunks(4)
        .zip(discs.chunks(4))
        .filter(|(a, b)| *a != BACKGROUND && *b != BACKGROUND)
        .collect();
    let close = both
        .iter()
        .filter(|(a, b)| (0..3).all(|k| a[k].abs_diff(b[k]) <= 8))
        .count();
    assert!(
        close * 10 >= both.len() * 9,
        "{close} of {} pixels agree",
        both.len()
    );
    // The box is red where it projects, in front of the plane.
    let box_centre = camera.unproject([48.0, 36.0], 0.8);
    let at = pixel_of(
        &test_camera(),
        [box_centre[0] as f32, box_centre[1] as f32, 0.8],
    );
    assert_eq!(
        dominant_channel(rgba_at(&mesh, at)),
        0,
        "{:?}",
        rgba_at(&mesh, at)
    );
    // A small budget draws a coarser level.
    let (_, coarse) = draw(&cloud, Some(1500));
    assert!(coarse.mesh_stride > Some(2), "{coarse:?}");
}

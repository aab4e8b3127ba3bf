//! `lilac scene ...` and `lilac bench unproject`.
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Subcommand;
use lilac_core::camera::PinholeCamera;
use lilac_core::format::LoadedEpisode;
use lilac_core::geometry;
use lilac_core::rng::Rng;
use lilac_core::scene::{self, DepthEncoding, DepthMap, Intrinsics, RgbImage, Scene};
use lilac_core::stats;

#[derive(Subcommand)]
pub enum SceneCommand {
    /// Print image size, depth statistics and the point cloud's centroid.
    Info(InfoArgs),
}

/// Arguments of `lilac scene info`: loose files (`--rgb` ...) or a Robot Flow episode (`--episode`).
#[derive(clap::Args)]
pub struct InfoArgs {
    /// Colour image (PNG, JPEG, PPM).
    #[arg(long, required_unless_present = "episode", conflicts_with = "episode")]
    rgb: Option<PathBuf>,
    /// Depth image aligned with the colour image.
    #[arg(long, requires = "rgb")]
    depth: Option<PathBuf>,
    /// Metres per raw unit for png16 depth (default 0.001; TUM uses 0.0002).
    #[arg(long, requires = "depth")]
    depth_scale: Option<f64>,
    /// Depth encoding: png16 (metres = raw x scale), tum (png16 x 0.0002), sun (SUN RGB-D), nyu (NYU raw disparity PGM).
    #[arg(long, requires = "depth", default_value = "png16")]
    depth_format: String,
    /// Intrinsics as fx,fy,cx,cy or a JSON file; without them a centred 60° horizontal-FOV camera is assumed.
    #[arg(long, requires = "rgb", allow_hyphen_values = true)]
    intrinsics: Option<String>,
    /// A Robot Flow episode folder (holding episode.json) instead of loose files.
    #[arg(long)]
    episode: Option<PathBuf>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

pub fn run(c: SceneCommand) -> anyhow::Result<()> {
    match c {
        SceneCommand::Info(a) => info(a),
    }
}

/// Where the scene's intrinsics came from.
#[derive(Clone, Copy)]
enum CameraSource {
    Given,
    Default,
    Episode,
}

impl CameraSource {
    fn as_str(self) -> &'static str {
        match self {
            CameraSource::Given => "given",
            CameraSource::Default => "default_60deg_hfov",
            CameraSource::Episode => "episode",
        }
    }
}

fn info(a: InfoArgs) -> anyhow::Result<()> {
    let (scene, source, depth_desc): (Scene, CameraSource, Option<(PathBuf, String)>) =
        if let Some(dir) = &a.episode {
            let ep = LoadedEpisode::load(dir)?;
            let depth_desc = ep.episode.depth.as_ref().map(|d| {
                let scale = ep.episode.depth_scale.unwrap_or(scene::DEFAULT_DEPTH_SCALE);
                (dir.join(d), DepthEncoding::Png16 { scale }.describe())
            });
            (ep.scene, CameraSource::Episode, depth_desc)
        } else {
            let rgb = a.rgb.as_ref().context("--rgb or --episode is required")?;
            let intrinsics = a
                .intrinsics
                .as_deref()
                .map(Intrinsics::parse_arg)
                .transpose()?;
            let source = if intrinsics.is_some() {
                CameraSource::Given
            } else {
                CameraSource::Default
            };
            let depth = match &a.depth {
                Some(path) => Some((
                    path.as_path(),
                    DepthEncoding::from_name(&a.depth_format, a.depth_scale)?,
                )),
                None => None,
            };
            let depth_desc = depth.map(|(p, e)| (p.to_path_buf(), e.describe()));
            (
                scene::load_loose(rgb, depth, intrinsics)?,
                source,
                depth_desc,
            )
        };
    let cam = scene.camera;
    let stats = scene.depth.as_ref().and_then(DepthMap::stats);
    let cloud = scene
        .depth
        .as_ref()
        .map(|d| geometry::unproject(d, &scene.rgb, &cam));
    let centroid = cloud.as_ref().and_then(|c| c.centroid());

    if a.json {
        let depth = match (&scene.depth, &depth_desc) {
            (Some(d), Some((path, enc))) => serde_json::json!({
                "file": path.display().to_string(),
                "encoding": enc,
                "pixel_count": d.depth_m.len(),
                "valid_count": stats.map_or(0, |s| s.valid_count),
                "min_m": stats.map(|s| s.min_m),
                "median_m": stats.map(|s| s.median_m),
                "max_m": stats.map(|s| s.max_m),
            }),
            _ => serde_json::Value::Null,
        };
        let out = serde_json::json!({
            "scene": scene.name,
            "width": scene.rgb.width(),
            "height": scene.rgb.height(),
            "camera": cam,
            "camera_source": source.as_str(),
            "depth": depth,
            "points": cloud.as_ref().map_or(0, |c| c.len()),
            "centroid_m": centroid,
        });
        println!("{}", serde_json::to_string(&out)?);
        return Ok(());
    }

    println!("scene        {}", scene.name);
    println!("image        {}x{}", scene.rgb.width(), scene.rgb.height());
    let note = match source {
        CameraSource::Given => "given",
        CameraSource::Episode => "from episode.json",
        CameraSource::Default => {
            "ASSUMED: no intrinsics given, centred camera with 60 deg horizontal FOV"
        }
    };
    println!(
        "camera       fx {:.3} fy {:.3} cx {:.3} cy {:.3} ({note})",
        cam.fx, cam.fy, cam.cx, cam.cy
    );
    match (&scene.depth, &depth_desc) {
        (Some(d), Some((path, enc))) => {
            println!("depth        {} as {enc}", path.display());
            let valid = stats.map_or(0, |s| s.valid_count);
            let total = d.depth_m.len();
            println!(
                "valid depth  {valid} / {total} pixels ({:.1} %)",
                100.0 * valid as f64 / total.max(1) as f64
            );
            match stats {
                Some(s) => println!(
                    "depth [m]    min {:.4}  median {:.4}  max {:.4}",
                    s.min_m, s.median_m, s.max_m
                ),
                None => println!("depth [m]    no valid readings"),
            }
            match centroid {
                Some(c) => println!(
                    "centroid [m] x {:.5}  y {:.5}  z {:.5}  ({} points, camera frame: x right, y down, z forward)",
                    c[0],
                    c[1],
                    c[2],
                    cloud.as_ref().map_or(0, |c| c.len())
                ),
                None => println!("centroid [m] none (no valid depth)"),
            }
        }
        _ => println!("depth        none (no point cloud)"),
    }
    Ok(())
}

/// Arguments of `lilac bench unproject`.
#[derive(clap::Args)]
pub struct BenchUnprojectArgs {
    #[arg(long, default_value_t = 640)]
    width: u32,
    #[arg(long, default_value_t = 480)]
    height: u32,
    #[arg(long, default_value_t = 200)]
    iters: usize,
    /// Seed of the synthetic frame.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// A synthetic RGB-D frame: a tilted, rippled plane with a box on it; ~20 % of depth pixels missing at random.
fn synthetic_frame(width: u32, height: u32, seed: u64) -> anyhow::Result<(DepthMap, RgbImage)> {
    let mut rng = Rng::new(seed);
    let (w, h) = (width as usize, height as usize);
    let mut depth_m = vec![0.0f32; w * h];
    let mut rgb_raw = vec![0u8; w * h * 3];
    for y in 0..h {
        for x in 0..w {
            let (u, v) = (x as f64 / w as f64, y as f64 / h as f64);
            let mut z = 1.2 + 0.8 * (1.0 - v) + 0.05 * (6.0 * u).sin();
            if (0.35..0.6).contains(&u) && (0.4..0.7).contains(&v) {
                z -= 0.25;
            }
            let missing = rng.chance(0.2);
            depth_m[y * w + x] = if missing { 0.0 } else { z as f32 };
            let i = (y * w + x) * 3;
            rgb_raw[i..i + 3].copy_from_slice(&[(u * 255.0) as u8, (v * 255.0) as u8, 128]);
        }
    }
    let rgb = RgbImage::from_raw(width, height, rgb_raw)
        .context("synthetic colour buffer has the wrong size")?;
    Ok((
        DepthMap {
            width,
            height,
            depth_m,
        },
        rgb,
    ))
}

/// `lilac bench unproject`: unprojects a synthetic frame `iters` times and prints mean, p50, p95
/// (nearest rank) and min.
pub fn bench_unproject(a: BenchUnprojectArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        a.width > 0 && a.height > 0,
        "--width and --height must be positive"
    );
    anyhow::ensure!(a.iters > 0, "--iters must be positive");
    let (depth, rgb) = synthetic_frame(a.width, a.height, a.seed)?;
    let cam = PinholeCamera::centred(
        a.width,
        a.height,
        scene::default_camera(a.width, a.height).fx,
    );
    let valid = depth.valid_count();
    for _ in 0..3 {
        std::hint::black_box(geometry::unproject(&depth, &rgb, &cam));
    }
    let mut times_ms = Vec::with_capacity(a.iters);
    let mut points = 0;
    for _ in 0..a.iters {
        let t0 = Instant::now();
        let cloud = geometry::unproject(std::hint::black_box(&depth), &rgb, &cam);
        times_ms.push(t0.elapsed().as_secs_f64() * 1e3);
        points = std::hint::black_box(cloud).len();
    }
    stats::sort(&mut times_ms);
    let mean = stats::mean(&times_ms).unwrap_or(f64::NAN);
    let pct = |p: f64| stats::percentile_nearest_rank_sorted(&times_ms, p);
    if a.json {
        let out = serde_json::json!({
            "width": a.width,
            "height": a.height,
            "iters": a.iters,
            "seed": a.seed,
            "valid_depth_pixels": valid,
            "pixels": depth.depth_m.len(),
            "points": points,
            "mean_ms": mean,
            "p50_ms": pct(0.5),
            "p95_ms": pct(0.95),
            "min_ms": times_ms[0],
            "mpoints_per_s": points as f64 / mean / 1e3,
        });
        println!("{}", serde_json::to_string(&out)?);
        return Ok(());
    }
    println!(
        "unproject {}x{}: {valid} valid depth pixels ({:.1} %), {points} points, {} iterations",
        a.width,
        a.height,
        100.0 * valid as f64 / depth.depth_m.len() as f64,
        a.iters
    );
    println!(
        "mean {mean:.3} ms   p50 {:.3} ms   p95 {:.3} ms   min {:.3} ms   ({:.1} Mpoints/s at the mean; goal <= 5 ms at 640x480)",
        pct(0.5),
        pct(0.95),
        times_ms[0],
        points as f64 / mean / 1e3
    );
    Ok(())
}

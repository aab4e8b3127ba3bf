//! Command-line arguments of `lilac-studio` (hand-parsed: the app has no clap dependency).

use std::path::PathBuf;

/// What `lilac-studio [PATH] [--bench-view POINTS] [--frames N]` was asked to do.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StudioArgs {
    /// An episode folder or a whole set (folder with `dataset.json`) to open.
    pub path: Option<PathBuf>,
    /// Run the 3D view benchmark with this many points instead of opening a window.
    pub bench_view_points: Option<usize>,
    /// Frames rendered by the benchmark.
    pub bench_frames: usize,
    /// Run the big-set opening benchmark on this set instead of opening a window.
    pub bench_open: Option<PathBuf>,
    /// Episodes visited by `--bench-open`.
    pub bench_visits: usize,
    /// Run the arrow-drag stage benchmark with this many drags instead of opening a window.
    pub bench_drag: Option<usize>,
    /// Loose files to open instead of an episode: `--rgb`, `--depth`, `--depth-format`, `--depth-scale`, `--intrinsics`.
    pub loose: Option<LooseArgs>,
}

/// A scene from loose files.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LooseArgs {
    pub rgb: PathBuf,
    pub depth: Option<PathBuf>,
    /// `png16`, `tum`, `sun` or `nyu`.
    pub depth_format: String,
    pub depth_scale: Option<f64>,
    /// `fx,fy,cx,cy` or a JSON file.
    pub intrinsics: Option<String>,
}

impl StudioArgs {
    /// Parses `std::env::args()`.
    pub fn from_env() -> anyhow::Result<Self> {
        Self::parse(std::env::args().skip(1))
    }

    /// Parses arguments (without the program name).
    pub fn parse(args: impl IntoIterator<Item = String>) -> anyhow::Result<Self> {
        let mut out = StudioArgs {
            bench_frames: 60,
            bench_visits: 200,
            ..Default::default()
        };
        let mut it = args.into_iter();
        while let Some(a) = it.next() {
            match a.as_str() {
                "-h" | "--help" => {
                    println!(
                        "LILAC Studio\n\nUsage: lilac-studio [PATH]\n\n  PATH  an episode folder or a Robot Flow set (folder with dataset.json);\n        without it the bundled default scenes open.\n\nLoose files instead of PATH:\n  --rgb FILE            colour image (PNG, JPEG, PPM)\n  --depth FILE          depth aligned with the colour image\n  --depth-format F      png16 (default), tum, sun or nyu\n  --depth-scale S       metres per raw unit for png16 (default 0.001)\n  --intrinsics I        fx,fy,cx,cy or a JSON file (default: 60 degree horizontal FOV)\n\nOptions:\n  --bench-view POINTS  render the 3D view offscreen and print frame times\n  --frames N           frames for --bench-view (default 60)\n  --bench-open SET     open SET without a window: time to the first episode, episodes visited, peak memory\n  --visits N           episodes visited by --bench-open (default 200)\n  --bench-drag N       N arrow drags on the bundled scene: time per stage to the robot pose and joint panel\n"
                    );
                    std::process::exit(0);
                }
                "--bench-view" => {
                    let v = it
                        .next()
                        .ok_or_else(|| anyhow::anyhow!("--bench-view needs a point count"))?;
                    out.bench_view_points = Some(
                        v.parse()
                            .map_err(|_| anyhow::anyhow!("--bench-view: {v:?} is not a count"))?,
                    );
                }
                "--rgb" | "--depth" | "--depth-format" | "--depth-scale" | "--intrinsics" => {
                    let v = it
                        .next()
                        .ok_or_else(|| anyhow::anyhow!("{a} needs a value"))?;
                    let l = out.loose.get_or_insert_with(|| LooseArgs {
                        depth_format: "png16".into(),
                        ..Default::default()
                    });
                    match a.as_str() {
                        "--rgb" => l.rgb = PathBuf::from(v),
                        "--depth" => l.depth = Some(PathBuf::from(v)),
                        "--depth-format" => l.depth_format = v,
                        "--depth-scale" => {
                            l.depth_scale = Some(v.parse().map_err(|_| {
                                anyhow::anyhow!("--depth-scale: {v:?} is not a number")
                            })?)
                        }
                        _ => l.intrinsics = Some(v),
                    }
                }
                "--bench-drag" => {
                    let v = it
                        .next()
                        .ok_or_else(|| anyhow::anyhow!("--bench-drag needs a number of drags"))?;
                    out.bench_drag = Some(
                        v.parse()
                            .map_err(|_| anyhow::anyhow!("--bench-drag: {v:?} is not a number"))?,
                    );
                }
                "--bench-open" => {
                    let v = it
                        .next()
                        .ok_or_else(|| anyhow::anyhow!("--bench-open needs a set folder"))?;
                    out.bench_open = Some(PathBuf::from(v));
                }
                "--visits" => {
                    let v = it
                        .next()
                        .ok_or_else(|| anyhow::anyhow!("--visits needs a number"))?;
                    out.bench_visits = v
                        .parse()
                        .map_err(|_| anyhow::anyhow!("--visits: {v:?} is not a number"))?;
                }
                "--frames" => {
                    let v = it
                        .next()
                        .ok_or_else(|| anyhow::anyhow!("--frames needs a number"))?;
                    out.bench_frames = v
                        .parse()
                        .map_err(|_| anyhow::anyhow!("--frames: {v:?} is not a number"))?;
                }
                flag if flag.starts_with('-') => {
                    anyhow::bail!("unknown option {flag} (see --help)")
                }
                path => {
                    if out.path.is_some() {
                        anyhow::bail!("only one PATH can be opened, got a second: {path}");
                    }
                    out.path = Some(PathBuf::from(path));
                }
            }
        }
        if let Some(l) = &out.loose {
            if l.rgb.as_os_str().is_empty() {
                anyhow::bail!(
                    "--depth, --depth-format, --depth-scale and --intrinsics need --rgb COLOUR"
                );
            }
            if out.path.is_some() {
                anyhow::bail!("give either PATH or --rgb, not both");
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_path_and_bench() {
        let a =
            StudioArgs::parse(["set".to_string(), "--bench-view".into(), "1000".into()]).unwrap();
        assert_eq!(a.path, Some(PathBuf::from("set")));
        assert_eq!(a.bench_view_points, Some(1000));
        assert!(StudioArgs::parse(["--bogus".to_string()]).is_err());
        assert!(StudioArgs::parse(["a".to_string(), "b".into()]).is_err());
        let l = StudioArgs::parse([
            "--rgb".to_string(),
            "c.png".into(),
            "--depth-scale".into(),
            "0.0002".into(),
        ])
        .unwrap();
        assert_eq!(l.loose.as_ref().map(|l| l.depth_scale), Some(Some(0.0002)));
        assert!(StudioArgs::parse(["--depth".to_string(), "d.png".into()]).is_err());
    }
}

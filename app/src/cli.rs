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
}

impl StudioArgs {
    /// Parses `std::env::args()`.
    pub fn from_env() -> anyhow::Result<Self> {
        Self::parse(std::env::args().skip(1))
    }

    /// Parses arguments (without the program name).
    pub fn parse(args: impl IntoIterator<Item = String>) -> anyhow::Result<Self> {
        let mut out = StudioArgs { bench_frames: 60, ..Default::default() };
        let mut it = args.into_iter();
        while let Some(a) = it.next() {
            match a.as_str() {
                "-h" | "--help" => {
                    println!(
                        "LILAC Studio\n\nUsage: lilac-studio [PATH]\n\n  PATH  an episode folder or a Robot Flow set (folder with dataset.json);\n        without it the bundled default scenes open.\n\nOptions:\n  --bench-view POINTS  render the 3D view offscreen and print frame times\n  --frames N           frames for --bench-view (default 60)\n"
                    );
                    std::process::exit(0);
                }
                "--bench-view" => {
                    let v = it.next().ok_or_else(|| anyhow::anyhow!("--bench-view needs a point count"))?;
                    out.bench_view_points =
                        Some(v.parse().map_err(|_| anyhow::anyhow!("--bench-view: {v:?} is not a count"))?);
                }
                "--frames" => {
                    let v = it.next().ok_or_else(|| anyhow::anyhow!("--frames needs a number"))?;
                    out.bench_frames = v.parse().map_err(|_| anyhow::anyhow!("--frames: {v:?} is not a number"))?;
                }
                flag if flag.starts_with('-') => anyhow::bail!("unknown option {flag} (see --help)"),
                path => {
                    if out.path.is_some() {
                        anyhow::bail!("only one PATH can be opened, got a second: {path}");
                    }
                    out.path = Some(PathBuf::from(path));
                }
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
        let a = StudioArgs::parse(["set".to_string(), "--bench-view".into(), "1000".into()]).unwrap();
        assert_eq!(a.path, Some(PathBuf::from("set")));
        assert_eq!(a.bench_view_points, Some(1000));
        assert!(StudioArgs::parse(["--bogus".to_string()]).is_err());
        assert!(StudioArgs::parse(["a".to_string(), "b".into()]).is_err());
    }
}

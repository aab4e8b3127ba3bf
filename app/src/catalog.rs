//! Where episodes come from: the bundled default set, a set folder or a single episode folder.

use std::path::{Path, PathBuf};

use lilac_core::format::{Dataset, DatasetIndex, LoadedEpisode};
use lilac_core::scene::SceneError;

mod bundled {
    include!(concat!(env!("OUT_DIR"), "/default_assets.rs"));
}

/// The bundled default flow checkpoint's safetensors bytes, if this build has one: embedded as
/// byte planes by `app/build.rs`, or on the web downloaded (`crate::web_models`; `None` until it
/// has arrived); joined once here.
pub fn bundled_flow_model() -> Option<&'static [u8]> {
    static MODEL: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    if let Some(model) = MODEL.get() {
        return Some(model);
    }
    #[cfg(target_arch = "wasm32")]
    let downloaded = crate::web_models::downloaded_flow_model_planes();
    #[cfg(not(target_arch = "wasm32"))]
    let downloaded = None;
    let (planar, n) = bundled::DEFAULT_FLOW_MODEL_PLANES.or(downloaded)?;
    Some(MODEL.get_or_init(|| lilac_core::byte_planes::join_safetensors(planar, n)))
}

/// Where a web build downloads the bundled flow checkpoint's byte planes from (relative to the
/// page) and their count, when it does not embed it (`app/build.rs`, `scripts/build-web.sh`).
pub const FETCHED_FLOW_MODEL: Option<(&str, usize)> = bundled::DEFAULT_FLOW_MODEL_URL;

/// Where the episodes of a [`Catalog`] are read from.
#[derive(Clone, Debug)]
pub enum CatalogSource {
    /// `assets/default-set`, embedded in the binary.
    Bundled,
    /// A Robot Flow set on disk (folder with `dataset.json`).
    Set(PathBuf),
    /// A single episode folder (with `episode.json`).
    Episode(PathBuf),
    /// Loose colour (+ depth, intrinsics) files, already loaded.
    Loose(Box<LoadedEpisode>),
}

/// One entry of the list to step through.
#[derive(Clone, Debug, PartialEq)]
pub struct CatalogEntry {
    pub id: String,
    /// Split name (`train`, `val`, `test`) or empty.
    pub split: String,
}

/// A list of episodes that can be loaded one at a time.
#[derive(Clone, Debug)]
pub struct Catalog {
    pub source: CatalogSource,
    pub entries: Vec<CatalogEntry>,
}

fn entries_of(index: &DatasetIndex) -> Vec<CatalogEntry> {
    let mut out = Vec::new();
    let mut push = |split: &str, ids: &Vec<String>| {
        out.extend(ids.iter().map(|id| CatalogEntry {
            id: id.clone(),
            split: split.to_string(),
        }));
    };
    for s in ["train", "val", "test"] {
        if let Some(ids) = index.splits.get(s) {
            push(s, ids);
        }
    }
    for (s, ids) in &index.splits {
        if !["train", "val", "test"].contains(&s.as_str()) {
            push(s, ids);
        }
    }
    out
}

fn bundled_file(rel: &str) -> Option<&'static [u8]> {
    bundled::DEFAULT_SET
        .iter()
        .find(|(p, _)| *p == rel)
        .map(|(_, b)| *b)
}

impl Catalog {
    /// The bundled default scenes.
    pub fn bundled() -> anyhow::Result<Self> {
        let bytes = bundled_file("dataset.json").ok_or_else(|| {
            anyhow::anyhow!("this build has no bundled scenes (assets/default-set is missing)")
        })?;
        let index: DatasetIndex = serde_json::from_slice(bytes)
            .map_err(|e| anyhow::anyhow!("bundled assets/default-set/dataset.json: {e}"))?;
        Ok(Self {
            source: CatalogSource::Bundled,
            entries: entries_of(&index),
        })
    }

    /// Opens a set folder (with `dataset.json`) or a single episode folder (with `episode.json`).
    pub fn open(path: &Path) -> anyhow::Result<Self> {
        if path.join("dataset.json").is_file() {
            let ds = Dataset::open(path)?;
            Ok(Self {
                source: CatalogSource::Set(path.to_path_buf()),
                entries: entries_of(&ds.index),
            })
        } else if path.join("episode.json").is_file() {
            let ep = lilac_core::format::Episode::read(&path.join("episode.json"))?;
            Ok(Self {
                source: CatalogSource::Episode(path.to_path_buf()),
                entries: vec![CatalogEntry {
                    id: ep.id,
                    split: String::new(),
                }],
            })
        } else if path.is_dir() {
            anyhow::bail!(
                "{}: neither a Robot Flow set (dataset.json) nor an episode (episode.json)",
                path.display()
            )
        } else {
            anyhow::bail!("{}: no such folder", path.display())
        }
    }

    /// A scene from loose files (colour, optional depth and intrinsics), as an episode without tracks.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn loose(args: &crate::cli::LooseArgs) -> anyhow::Result<Self> {
        use lilac_core::scene::{load_loose, DepthEncoding, Intrinsics};
        let encoding = DepthEncoding::from_name(&args.depth_format, args.depth_scale)?;
        let intrinsics = args
            .intrinsics
            .as_deref()
            .map(Intrinsics::parse_arg)
            .transpose()?;
        let scene = load_loose(
            &args.rgb,
            args.depth.as_deref().map(|d| (d, encoding)),
            intrinsics,
        )?;
        Ok(Self::from_loose_scene(
            scene,
            &args.rgb,
            args.depth.as_ref().map(|d| d.display().to_string()),
        ))
    }

    /// A catalog of one loose-files scene (colour file `rgb`, depth file name `depth`).
    pub fn from_loose_scene(
        scene: lilac_core::scene::Scene,
        rgb: &Path,
        depth: Option<String>,
    ) -> Self {
        let id = rgb
            .file_stem()
            .map_or("scene".into(), |s| s.to_string_lossy().to_string());
        let episode = lilac_core::format::Episode {
            format: "robot-flow-episode".into(),
            version: lilac_core::format::FORMAT_VERSION,
            id: id.clone(),
            source: "loose files".into(),
            instruction: String::new(),
            image: rgb.display().to_string(),
            depth,
            depth_scale: None,
            camera: scene.camera,
            world_from_camera: None,
            target_bbox: None,
            mllm_bbox: None,
            tracks: Vec::new(),
            visibility: None,
            visual_prompt: None,
            visual_prompt_error: None,
            ee_trajectory: None,
            tags: None,
            extensions: Default::default(),
        };
        let dir = rgb.parent().map(Path::to_path_buf).unwrap_or_default();
        let loaded = LoadedEpisode {
            episode,
            dir,
            scene,
        };
        Self {
            source: CatalogSource::Loose(Box::new(loaded)),
            entries: vec![CatalogEntry {
                id,
                split: String::new(),
            }],
        }
    }

    /// A short description for the title bar.
    pub fn label(&self) -> String {
        match &self.source {
            CatalogSource::Bundled => "bundled default scenes".into(),
            CatalogSource::Set(p) | CatalogSource::Episode(p) => p.display().to_string(),
            CatalogSource::Loose(l) => format!("loose files: {}", l.episode.image),
        }
    }

    /// Stable key of the source, used to file sessions.
    pub fn key(&self) -> String {
        match &self.source {
            CatalogSource::Bundled => "bundled:default-set".into(),
            CatalogSource::Set(p) | CatalogSource::Episode(p) => p
                .canonicalize()
                .unwrap_or_else(|_| p.clone())
                .display()
                .to_string(),
            CatalogSource::Loose(l) => {
                let p = Path::new(&l.episode.image);
                format!(
                    "loose:{}",
                    p.canonicalize()
                        .unwrap_or_else(|_| p.to_path_buf())
                        .display()
                )
            }
        }
    }

    /// Loads entry `i` with its images.
    pub fn load(&self, i: usize) -> anyhow::Result<LoadedEpisode> {
        let entry = self
            .entries
            .get(i)
            .ok_or_else(|| anyhow::anyhow!("no episode {i} in this list"))?;
        Ok(match &self.source {
            CatalogSource::Bundled => {
                let dir = PathBuf::from("assets/default-set/episodes").join(&entry.id);
                let prefix = format!("episodes/{}/", entry.id);
                let json = bundled_file(&format!("{prefix}episode.json")).ok_or_else(|| {
                    anyhow::anyhow!("bundled episode {} has no episode.json", entry.id)
                })?;
                let json = std::str::from_utf8(json).map_err(|e| {
                    anyhow::anyhow!(
                        "bundled episode {}: episode.json is not UTF-8: {e}",
                        entry.id
                    )
                })?;
                LoadedEpisode::from_parts(&dir, json, |name| {
                    bundled_file(&format!("{prefix}{name}"))
                        .map(<[u8]>::to_vec)
                        .ok_or_else(|| SceneError::Io {
                            path: dir.join(name),
                            source: std::io::Error::new(
                                std::io::ErrorKind::NotFound,
                                "not bundled",
                            ),
                        })
                })?
            }
            CatalogSource::Set(root) => {
                LoadedEpisode::load(&root.join("episodes").join(&entry.id))?
            }
            CatalogSource::Episode(dir) => LoadedEpisode::load(dir)?,
            CatalogSource::Loose(l) => (**l).clone(),
        })
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_bundled_flow_model_is_the_checkpoint_file_byte_for_byte() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../assets/models/lilac-small.safetensors"
        );
        let file = std::fs::read(path).unwrap();
        assert_eq!(super::bundled_flow_model(), Some(file.as_slice()));
        // Embedded reordered (the byte planes are in use).
        let planes = super::bundled::DEFAULT_FLOW_MODEL_PLANES.map(|(p, _)| p);
        assert!(planes.is_some_and(|p| p != file.as_slice()));
        assert_eq!(super::FETCHED_FLOW_MODEL, None, "native builds embed it");
    }

    /// The web build's separate checkpoint file is written by `scripts/byte-planes.py`; the app
    /// joins it with `lilac_core::byte_planes`. The two must agree byte for byte.
    #[test]
    fn the_web_builds_checkpoint_file_is_the_byte_planes_the_app_joins() {
        let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
        let checkpoint = format!("{root}/assets/models/lilac-small.safetensors");
        let out = std::env::temp_dir().join(format!("lilac-planes-{}", std::process::id()));
        let run_script = || {
            std::process::Command::new("python3")
                .arg(format!("{root}/scripts/byte-planes.py"))
                .arg(&checkpoint)
                .args(["--planes", "2", "--out-dir"])
                .arg(&out)
                .output()
        };
        let Ok(run) = run_script() else {
            eprintln!("skipped: python3 is not installed");
            return;
        };
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        let name = String::from_utf8_lossy(&run.stdout).trim().to_string();
        let file = std::fs::read(&checkpoint).unwrap();
        let planar = std::fs::read(out.join(&name)).unwrap();
        assert_eq!(planar, lilac_core::byte_planes::split_safetensors(&file, 2));
        assert_eq!(lilac_core::byte_planes::join_safetensors(&planar, 2), file);
        // Named by its content: STEM.HASH.planes, the same name on a second run.
        let hash = name
            .strip_prefix("lilac-small.")
            .and_then(|n| n.strip_suffix(".planes"))
            .unwrap_or_default();
        assert!(
            hash.len() == 16 && hash.chars().all(|c| c.is_ascii_hexdigit()),
            "{name}"
        );
        let again = run_script().unwrap();
        assert_eq!(String::from_utf8_lossy(&again.stdout).trim(), name);
        let _ = std::fs::remove_dir_all(&out);
    }
}

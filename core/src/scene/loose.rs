//! Scenes from loose files: a colour image, optionally a depth image in a known [`DepthEncoding`] and
//! optionally hand-given [`Intrinsics`].
//!
//! Without intrinsics the scene gets [`default_camera`]: a centred principal point and a
//! **60° horizontal field of view** ([`DEFAULT_HFOV_DEG`]), `fx = fy = (W / 2) / tan(30°)`. Metric results
//! (point clouds, trajectories) are then only as right as that guess.

use std::path::Path;

use crate::camera::PinholeCamera;

use super::{
    check_same_size, decode_rgb, read_bytes, DepthEncoding, Intrinsics, Scene, SceneError,
};

/// Horizontal field of view assumed when no intrinsics are given, degrees.
pub const DEFAULT_HFOV_DEG: f64 = 60.0;

/// The camera assumed without intrinsics: centred, square pixels, 60° horizontal field of view.
pub fn default_camera(width: u32, height: u32) -> PinholeCamera {
    let focal_px = (width as f64 / 2.0) / (DEFAULT_HFOV_DEG.to_radians() / 2.0).tan();
    PinholeCamera::centred(width, height, focal_px)
}

/// Builds a scene from file contents (for the web build, where files arrive as bytes).
/// The paths are only used in messages and for the scene's name (the colour file's stem).
pub fn decode_loose(
    rgb_bytes: &[u8],
    rgb_path: &Path,
    depth: Option<(&[u8], &Path, DepthEncoding)>,
    intrinsics: Option<Intrinsics>,
) -> Result<Scene, SceneError> {
    let rgb = decode_rgb(rgb_bytes, rgb_path)?;
    let depth = match depth {
        Some((bytes, depth_path, encoding)) => {
            encoding.validate()?;
            let d = encoding.decode(bytes, depth_path)?;
            check_same_size(&rgb, &d, rgb_path, depth_path)?;
            Some(d)
        }
        None => None,
    };
    let camera = match intrinsics {
        Some(i) => i.camera_for(rgb.width(), rgb.height())?,
        None => default_camera(rgb.width(), rgb.height()),
    };
    let name = rgb_path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "scene".into());
    Ok(Scene {
        name,
        rgb,
        depth,
        camera,
    })
}

/// Loads a scene from a colour file, an optional depth file with its encoding, and optional intrinsics
/// (a [`PinholeCamera`] converts with `.into()`). Without intrinsics, [`default_camera`] (60° HFOV) is used.
pub fn load_loose(
    rgb: &Path,
    depth: Option<(&Path, DepthEncoding)>,
    intrinsics: Option<Intrinsics>,
) -> Result<Scene, SceneError> {
    // Check cheap arguments before reading anything.
    if let Some((_, encoding)) = depth {
        encoding.validate()?;
    }
    if let Some(i) = &intrinsics {
        i.validate()?;
    }
    let rgb_bytes = read_bytes(rgb)?;
    let depth_bytes = match depth {
        Some((path, _)) => Some(read_bytes(path)?),
        None => None,
    };
    let depth_arg = match (depth, depth_bytes.as_deref()) {
        (Some((path, encoding)), Some(bytes)) => Some((bytes, path, encoding)),
        _ => None,
    };
    decode_loose(&rgb_bytes, rgb, depth_arg, intrinsics)
}

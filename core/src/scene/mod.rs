//! RGB-D scenes: colour, optional metric depth and pinhole intrinsics, from episodes or loose files.

use std::path::{Path, PathBuf};

use crate::camera::PinholeCamera;

mod depth_encoding;
mod intrinsics;
mod loose;
pub mod objects;
mod resize;

pub use depth_encoding::{
    decode_nyu_disparity, decode_png16_depth, decode_png16_raw, decode_sun_depth,
    nyu_disparity_to_m, parse_pgm_header, sun_raw_to_mm, DepthEncoding, PgmHeader,
    DEFAULT_DEPTH_SCALE, NYU_INVALID_DISPARITY, NYU_MAX_DEPTH_M, TUM_DEPTH_SCALE,
};
pub use image::RgbImage;
pub use intrinsics::Intrinsics;
pub use loose::{decode_loose, default_camera, load_loose, DEFAULT_HFOV_DEG};
pub use resize::resize_square;

/// Metric depth aligned with the colour image; `0.0` marks "no reading".
#[derive(Clone, Debug, PartialEq)]
pub struct DepthMap {
    pub width: u32,
    pub height: u32,
    /// Row-major depth along the optical axis, metres; 0 = invalid.
    pub depth_m: Vec<f32>,
}

impl DepthMap {
    /// Depth at integer pixel `(x, y)`, `None` outside the image or where there is no reading.
    pub fn get(&self, x: i64, y: i64) -> Option<f32> {
        if x < 0 || y < 0 || x >= self.width as i64 || y >= self.height as i64 {
            return None;
        }
        let d = self.depth_m[(y as usize) * self.width as usize + x as usize];
        (d.is_finite() && d > 0.0).then_some(d)
    }

    /// Whether any pixel has a valid reading (stops at the first one; cheap enough for every frame).
    pub fn has_valid(&self) -> bool {
        self.depth_m.iter().any(|d| d.is_finite() && *d > 0.0)
    }

    /// Number of pixels with a valid reading.
    pub fn valid_count(&self) -> usize {
        self.depth_m
            .iter()
            .filter(|d| d.is_finite() && **d > 0.0)
            .count()
    }

    /// Count, min, median and max of the valid readings; `None` when there are none.
    pub fn stats(&self) -> Option<DepthStats> {
        let mut valid: Vec<f32> = self
            .depth_m
            .iter()
            .copied()
            .filter(|d| d.is_finite() && *d > 0.0)
            .collect();
        if valid.is_empty() {
            return None;
        }
        valid.sort_unstable_by(f32::total_cmp);
        let n = valid.len();
        let sorted_m: Vec<f64> = valid.iter().map(|&d| d as f64).collect();
        Some(DepthStats {
            valid_count: n,
            pixel_count: self.depth_m.len(),
            min_m: sorted_m[0],
            median_m: crate::stats::median_sorted(&sorted_m),
            max_m: sorted_m[n - 1],
        })
    }
}

/// Summary of a depth map's valid readings (the median of an even count is the mean of the middle two).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DepthStats {
    pub valid_count: usize,
    pub pixel_count: usize,
    pub min_m: f64,
    pub median_m: f64,
    pub max_m: f64,
}

/// A colour image with optional depth and its intrinsics.
#[derive(Clone, Debug)]
pub struct Scene {
    pub name: String,
    pub rgb: RgbImage,
    pub depth: Option<DepthMap>,
    pub camera: PinholeCamera,
}

/// Everything that can go wrong reading a scene, naming the file.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("{path}: cannot read: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not a readable image: {message}")]
    Decode { path: PathBuf, message: String },
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
    #[error("colour {rgb} is {rgb_w}x{rgb_h} but depth {depth} is {depth_w}x{depth_h}: they must be aligned")]
    SizeMismatch {
        rgb: PathBuf,
        rgb_w: u32,
        rgb_h: u32,
        depth: PathBuf,
        depth_w: u32,
        depth_h: u32,
    },
    #[error("intrinsics: {0}")]
    Intrinsics(String),
    /// A bad option that names no file (e.g. a non-positive depth scale or an unknown depth format).
    #[error("{message}")]
    BadArgument { message: String },
}

pub(crate) fn read_bytes(path: &Path) -> Result<Vec<u8>, SceneError> {
    crate::limits::read_capped(path, crate::limits::MAX_FILE_BYTES).map_err(|source| {
        SceneError::Io {
            path: path.to_path_buf(),
            source,
        }
    })
}

/// Decodes a colour image (PNG, JPEG, PPM/PNM) from bytes; `path` is only used in messages.
/// A 16-bit greyscale image is refused: it is almost certainly a depth map given as colour.
pub fn decode_rgb(bytes: &[u8], path: &Path) -> Result<RgbImage, SceneError> {
    if bytes.is_empty() {
        return Err(SceneError::Invalid {
            path: path.to_path_buf(),
            message: "file is empty, expected a colour image".into(),
        });
    }
    let img = image::load_from_memory(bytes).map_err(|e| SceneError::Decode {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    if img.width() == 0 || img.height() == 0 {
        return Err(SceneError::Invalid {
            path: path.to_path_buf(),
            message: "image is empty (0 pixels)".into(),
        });
    }
    if matches!(
        img,
        image::DynamicImage::ImageLuma16(_) | image::DynamicImage::ImageLumaA16(_)
    ) {
        return Err(SceneError::Invalid {
            path: path.to_path_buf(),
            message: "this is a 16-bit greyscale image, which looks like a depth map, not a colour image \
                      (were colour and depth swapped?)"
                .into(),
        });
    }
    Ok(img.to_rgb8())
}

/// Reads a colour image file.
pub fn load_rgb(path: &Path) -> Result<RgbImage, SceneError> {
    decode_rgb(&read_bytes(path)?, path)
}

/// Decodes a 16-bit greyscale depth PNG, metres = raw × `scale`, raw 0 = no reading
/// (same as [`DepthEncoding::Png16`]).
pub fn decode_depth_png(bytes: &[u8], scale: f64, path: &Path) -> Result<DepthMap, SceneError> {
    decode_png16_depth(bytes, scale, path)
}

/// Reads a 16-bit depth PNG.
pub fn load_depth_png(path: &Path, scale: f64) -> Result<DepthMap, SceneError> {
    decode_depth_png(&read_bytes(path)?, scale, path)
}

/// Errors unless colour and depth have the same size.
pub fn check_same_size(
    rgb: &RgbImage,
    depth: &DepthMap,
    rgb_path: &Path,
    depth_path: &Path,
) -> Result<(), SceneError> {
    if rgb.width() != depth.width || rgb.height() != depth.height {
        return Err(SceneError::SizeMismatch {
            rgb: rgb_path.to_path_buf(),
            rgb_w: rgb.width(),
            rgb_h: rgb.height(),
            depth: depth_path.to_path_buf(),
            depth_w: depth.width,
            depth_h: depth.height,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::DepthMap;

    #[test]
    fn has_valid_agrees_with_the_count() {
        let map = |depth_m: Vec<f32>| DepthMap {
            width: depth_m.len() as u32,
            height: 1,
            depth_m,
        };
        for d in [
            vec![0.0, 0.0, 0.0],
            vec![0.0, f32::NAN, -1.0, f32::INFINITY],
            vec![0.0, 0.0, 1.5],
            vec![2.0],
        ] {
            let m = map(d);
            assert_eq!(m.has_valid(), m.valid_count() > 0, "{:?}", m.depth_m);
        }
        assert!(!map(vec![0.0, f32::NAN]).has_valid());
        assert!(map(vec![0.0, 0.7]).has_valid());
    }
}

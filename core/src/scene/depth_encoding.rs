//! How depth is stored on disk, and decoders from bytes into metric [`DepthMap`]s.
//!
//! - [`DepthEncoding::Png16`]: 16-bit greyscale PNG, metres = raw × `scale`, raw 0 = no reading
//!   (the Robot Flow format; `scale` 0.001 = millimetres, TUM RGB-D uses 0.0002).
//! - [`DepthEncoding::SunRgbd`]: SUN RGB-D's 16-bit PNG with the bits rotated:
//!   `mm = (raw >> 3) | (raw << 13)` (as u16), metres = mm / 1000.
//! - [`DepthEncoding::NyuDisparity`]: NYU Depth v2 raw Kinect disparity, a P5 PGM with maxval 65535 whose
//!   samples are little-endian (against the PGM spec); 2047 = no reading; metres = 351.3 / (1092.5 − raw).

use std::path::Path;

use super::{DepthMap, SceneError};

/// Millimetres: the Robot Flow format's default `depth_scale`.
pub const DEFAULT_DEPTH_SCALE: f64 = 0.001;
/// TUM RGB-D's depth scale (raw / 5000).
pub const TUM_DEPTH_SCALE: f64 = 0.0002;
/// NYU raw disparity that marks "no reading".
pub const NYU_INVALID_DISPARITY: u16 = 2047;
/// NYU depths beyond this (metres) are treated as invalid: the Kinect v1 does not measure that far,
/// and such values come from disparities next to the pole of `351.3 / (1092.5 − raw)`.
pub const NYU_MAX_DEPTH_M: f64 = 10.0;

const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A];

/// How a depth image encodes metric depth.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DepthEncoding {
    /// 16-bit greyscale PNG, metres = raw × `scale`, raw 0 = no reading.
    Png16 { scale: f64 },
    /// SUN RGB-D bit-rotated 16-bit PNG (millimetres after rotation).
    SunRgbd,
    /// NYU Depth v2 raw Kinect disparity, little-endian P5 PGM (maxval 65535).
    NyuDisparity,
}

impl Default for DepthEncoding {
    fn default() -> Self {
        DepthEncoding::Png16 {
            scale: DEFAULT_DEPTH_SCALE,
        }
    }
}

impl DepthEncoding {
    /// The names [`DepthEncoding::from_name`] accepts.
    pub const NAMES: [&'static str; 4] = ["png16", "tum", "sun", "nyu"];

    /// Parses a CLI name: `png16` (scale default 0.001), `tum` (png16 with scale default 0.0002),
    /// `sun`, `nyu`. A `scale` is only meaningful for `png16`/`tum` and is rejected for the others.
    pub fn from_name(name: &str, scale: Option<f64>) -> Result<Self, SceneError> {
        let bad = |message: String| SceneError::BadArgument { message };
        let encoding = match name.trim().to_ascii_lowercase().as_str() {
            "png16" | "png" => DepthEncoding::Png16 {
                scale: scale.unwrap_or(DEFAULT_DEPTH_SCALE),
            },
            "tum" => DepthEncoding::Png16 {
                scale: scale.unwrap_or(TUM_DEPTH_SCALE),
            },
            "sun" | "sunrgbd" | "sun-rgbd" => DepthEncoding::SunRgbd,
            "nyu" | "nyu-disparity" => DepthEncoding::NyuDisparity,
            other => {
                return Err(bad(format!(
                    "unknown depth format {other:?} (expected one of {})",
                    Self::NAMES.join(", ")
                )))
            }
        };
        if scale.is_some() && !matches!(encoding, DepthEncoding::Png16 { .. }) {
            return Err(bad(format!(
                "a depth scale only applies to png16/tum depth; the {name} format has a fixed conversion to metres"
            )));
        }
        encoding.validate()?;
        Ok(encoding)
    }

    /// A short name for messages (`png16 x 0.001`, `sun`, `nyu`).
    pub fn describe(&self) -> String {
        match self {
            DepthEncoding::Png16 { scale } => format!("png16 (metres = raw x {scale})"),
            DepthEncoding::SunRgbd => "sun (SUN RGB-D bit-rotated millimetres)".into(),
            DepthEncoding::NyuDisparity => "nyu (NYU raw disparity, little-endian PGM)".into(),
        }
    }

    /// Rejects a non-positive or non-finite PNG depth scale.
    pub fn validate(&self) -> Result<(), SceneError> {
        if let DepthEncoding::Png16 { scale } = *self {
            if !(scale.is_finite() && scale > 0.0) {
                return Err(SceneError::BadArgument {
                    message: format!("depth scale must be a finite positive number of metres per unit, got {scale}"),
                });
            }
        }
        Ok(())
    }

    /// Decodes depth bytes; `path` is only used in messages.
    pub fn decode(&self, bytes: &[u8], path: &Path) -> Result<DepthMap, SceneError> {
        match *self {
            DepthEncoding::Png16 { scale } => decode_png16_depth(bytes, scale, path),
            DepthEncoding::SunRgbd => decode_sun_depth(bytes, path),
            DepthEncoding::NyuDisparity => decode_nyu_disparity(bytes, path),
        }
    }

    /// Reads and decodes a depth file.
    pub fn load(&self, path: &Path) -> Result<DepthMap, SceneError> {
        let bytes = super::read_bytes(path)?;
        self.decode(&bytes, path)
    }
}

fn invalid(path: &Path, message: impl Into<String>) -> SceneError {
    SceneError::Invalid {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// Decodes a 16-bit greyscale PNG into its raw samples, with a clear message for every other kind of file.
pub fn decode_png16_raw(bytes: &[u8], path: &Path) -> Result<(u32, u32, Vec<u16>), SceneError> {
    if bytes.is_empty() {
        return Err(invalid(
            path,
            "file is empty, expected a 16-bit greyscale depth PNG",
        ));
    }
    if !bytes.starts_with(&PNG_SIGNATURE) {
        let hint = if bytes.starts_with(b"P5") {
            "this is a PGM file, not a PNG (for NYU raw disparity use the nyu depth format)"
        } else if let Ok(fmt) = image::guess_format(bytes) {
            return Err(invalid(
                path,
                format!(
                    "depth must be a 16-bit greyscale PNG, but this is a {fmt:?} file (were colour and depth swapped?)"
                ),
            ));
        } else {
            "not a PNG file (depth must be a 16-bit greyscale PNG)"
        };
        return Err(SceneError::Decode {
            path: path.to_path_buf(),
            message: hint.into(),
        });
    }
    let img = image::load_from_memory_with_format(bytes, image::ImageFormat::Png).map_err(|e| {
        SceneError::Decode {
            path: path.to_path_buf(),
            message: e.to_string(),
        }
    })?;
    let color = img.color();
    let luma16 = match img {
        image::DynamicImage::ImageLuma16(l) => l,
        image::DynamicImage::ImageLuma8(_) | image::DynamicImage::ImageLumaA8(_) => {
            return Err(invalid(
                path,
                format!(
                    "depth is an 8-bit greyscale PNG ({color:?}): 8 bits cannot hold metric depth; \
                     a 16-bit greyscale PNG is required (was this a depth visualisation?)"
                ),
            ))
        }
        _ if color.has_color() => {
            return Err(invalid(
                path,
                format!(
                    "this is a colour image ({color:?}), not a depth map: depth must be a 16-bit greyscale PNG \
                     (were colour and depth swapped?)"
                ),
            ))
        }
        _ => {
            return Err(invalid(
                path,
                format!("depth must be a 16-bit greyscale PNG without alpha, got {color:?}"),
            ))
        }
    };
    let (width, height) = luma16.dimensions();
    if width == 0 || height == 0 {
        return Err(invalid(path, "depth image is empty (0 pixels)"));
    }
    Ok((width, height, luma16.into_raw()))
}

/// 16-bit greyscale PNG depth, metres = raw × `scale`, raw 0 = no reading.
pub fn decode_png16_depth(bytes: &[u8], scale: f64, path: &Path) -> Result<DepthMap, SceneError> {
    DepthEncoding::Png16 { scale }.validate()?;
    let (width, height, raw) = decode_png16_raw(bytes, path)?;
    let depth_m = raw.iter().map(|&r| (r as f64 * scale) as f32).collect();
    Ok(DepthMap {
        width,
        height,
        depth_m,
    })
}

/// Undoes SUN RGB-D's bit rotation: millimetres = `(raw >> 3) | (raw << 13)` as u16.
pub fn sun_raw_to_mm(raw: u16) -> u16 {
    raw.rotate_right(3)
}

/// SUN RGB-D bit-rotated depth PNG, metres = rotated millimetres / 1000, 0 = no reading.
pub fn decode_sun_depth(bytes: &[u8], path: &Path) -> Result<DepthMap, SceneError> {
    let (width, height, raw) = decode_png16_raw(bytes, path)?;
    let depth_m = raw
        .iter()
        .map(|&r| sun_raw_to_mm(r) as f32 / 1000.0)
        .collect();
    Ok(DepthMap {
        width,
        height,
        depth_m,
    })
}

/// NYU raw disparity to metres; `None` for the invalid marker, non-positive or absurd (> 10 m) results.
pub fn nyu_disparity_to_m(raw: u16) -> Option<f32> {
    if raw == NYU_INVALID_DISPARITY {
        return None;
    }
    let depth_m = 351.3 / (1092.5 - raw as f64);
    (depth_m.is_finite() && depth_m > 0.0 && depth_m <= NYU_MAX_DEPTH_M).then_some(depth_m as f32)
}

/// A parsed binary PGM header: size, maxval and where the samples begin.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PgmHeader {
    pub width: u32,
    pub height: u32,
    pub maxval: u32,
    pub data_offset: usize,
}

/// Parses a P5 PGM header (whitespace and `#` comments between fields, one whitespace byte before the samples).
pub fn parse_pgm_header(bytes: &[u8], path: &Path) -> Result<PgmHeader, SceneError> {
    if bytes.is_empty() {
        return Err(invalid(path, "file is empty, expected a P5 PGM"));
    }
    if !bytes.starts_with(b"P5") {
        let what = if bytes.starts_with(&PNG_SIGNATURE) {
            "this is a PNG file; NYU raw disparity must be a binary P5 PGM (for PNG depth use png16, tum or sun)"
        } else if bytes.starts_with(b"P2") {
            "this is an ASCII (P2) PGM; NYU raw disparity must be a binary P5 PGM"
        } else {
            "not a binary PGM (missing the P5 magic number)"
        };
        return Err(SceneError::Decode {
            path: path.to_path_buf(),
            message: what.into(),
        });
    }
    let mut pos = 2usize;
    let mut fields = [0u32; 3];
    let names = ["width", "height", "maxval"];
    for (k, field) in fields.iter_mut().enumerate() {
        // Skip whitespace and comments.
        loop {
            match bytes.get(pos) {
                Some(b) if b.is_ascii_whitespace() => pos += 1,
                Some(b'#') => {
                    while let Some(&b) = bytes.get(pos) {
                        pos += 1;
                        if b == b'\n' || b == b'\r' {
                            break;
                        }
                    }
                }
                _ => break,
            }
        }
        let start = pos;
        while bytes.get(pos).is_some_and(|b| b.is_ascii_digit()) {
            pos += 1;
        }
        if start == pos {
            return Err(SceneError::Decode {
                path: path.to_path_buf(),
                message: format!(
                    "truncated or malformed PGM header: expected the {} as a number",
                    names[k]
                ),
            });
        }
        let text = std::str::from_utf8(&bytes[start..pos]).unwrap_or("");
        *field = text.parse().map_err(|_| SceneError::Decode {
            path: path.to_path_buf(),
            message: format!("PGM {} {text:?} is too large", names[k]),
        })?;
    }
    match bytes.get(pos) {
        Some(b) if b.is_ascii_whitespace() => pos += 1,
        _ => {
            return Err(SceneError::Decode {
                path: path.to_path_buf(),
                message: "truncated or malformed PGM header: no whitespace after maxval".into(),
            })
        }
    }
    let [width, height, maxval] = fields;
    Ok(PgmHeader {
        width,
        height,
        maxval,
        data_offset: pos,
    })
}

/// NYU Depth v2 raw disparity: P5 PGM, maxval 65535, little-endian samples, 2047 = no reading,
/// metres = 351.3 / (1092.5 − raw); non-positive or > 10 m results become 0 (no reading).
pub fn decode_nyu_disparity(bytes: &[u8], path: &Path) -> Result<DepthMap, SceneError> {
    let header = parse_pgm_header(bytes, path)?;
    if header.maxval != 65535 {
        return Err(invalid(
            path,
            format!(
                "PGM maxval is {}, but NYU raw disparity is stored with maxval 65535 (16-bit samples)",
                header.maxval
            ),
        ));
    }
    let (width, height) = (header.width, header.height);
    if width == 0 || height == 0 {
        return Err(invalid(
            path,
            format!("depth image is empty ({width}x{height})"),
        ));
    }
    let expected = (width as usize)
        .checked_mul(height as usize)
        .and_then(|n| n.checked_mul(2))
        .ok_or_else(|| invalid(path, format!("PGM size {width}x{height} is too large")))?;
    let data = &bytes[header.data_offset..];
    if data.len() < expected {
        return Err(SceneError::Decode {
            path: path.to_path_buf(),
            message: format!(
                "truncated PGM: {width}x{height} 16-bit samples need {expected} bytes, the file has {}",
                data.len()
            ),
        });
    }
    let depth_m = data[..expected]
        .chunks_exact(2)
        .map(|c| nyu_disparity_to_m(u16::from_le_bytes([c[0], c[1]])).unwrap_or(0.0))
        .collect();
    Ok(DepthMap {
        width,
        height,
        depth_m,
    })
}

//! Pinhole intrinsics in the OpenCV convention.

use serde::{Deserialize, Serialize};

/// Pinhole intrinsics of an image: `x = fx X / Z + cx`, `y = fy Y / Z + cy`, pixel centres at integers.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PinholeCamera {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

/// Why a set of intrinsics was rejected.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum IntrinsicsError {
    #[error("{name} must be a finite positive number, got {value}")]
    NotPositive { name: &'static str, value: f64 },
    #[error("{name} must be finite, got {value}")]
    NotFinite { name: &'static str, value: f64 },
    #[error("image size must be non-zero, got {width}x{height}")]
    EmptyImage { width: u32, height: u32 },
    #[error("image size {width}x{height} exceeds the {max} px limit per side")]
    TooLarge { width: u32, height: u32, max: u32 },
    #[error("{name} = {value:?} is not physical: it must lie in [{min}, {max}] pixels")]
    OutOfRange {
        name: &'static str,
        value: f64,
        min: f64,
        max: f64,
    },
}

/// Smallest focal length (pixels) accepted: below one pixel the field of view exceeds 180°
/// for any image and lifted points explode.
pub const MIN_FOCAL_PX: f64 = 1.0;
/// Largest focal length (pixels) accepted.
pub const MAX_FOCAL_PX: f64 = 1.0e7;

/// Checks focal lengths and principal point against the physical range; shared with
/// [`crate::scene::Intrinsics`]. Returns the offending field and a message.
pub fn check_intrinsic_values(fx: f64, fy: f64, cx: f64, cy: f64) -> Result<(), IntrinsicsError> {
    for (name, value) in [("fx", fx), ("fy", fy)] {
        if !(value.is_finite() && value > 0.0) {
            return Err(IntrinsicsError::NotPositive { name, value });
        }
        if !(MIN_FOCAL_PX..=MAX_FOCAL_PX).contains(&value) {
            return Err(IntrinsicsError::OutOfRange {
                name,
                value,
                min: MIN_FOCAL_PX,
                max: MAX_FOCAL_PX,
            });
        }
    }
    for (name, value) in [("cx", cx), ("cy", cy)] {
        if !value.is_finite() {
            return Err(IntrinsicsError::NotFinite { name, value });
        }
        let max = crate::limits::MAX_ABS_PIXEL;
        if value.abs() > max {
            return Err(IntrinsicsError::OutOfRange {
                name,
                value,
                min: -max,
                max,
            });
        }
    }
    Ok(())
}

impl PinholeCamera {
    /// A camera with a centred principal point (`cx = (W-1)/2`) and equal focal lengths.
    pub fn centred(width: u32, height: u32, focal_px: f64) -> Self {
        Self {
            width,
            height,
            fx: focal_px,
            fy: focal_px,
            cx: (width as f64 - 1.0) / 2.0,
            cy: (height as f64 - 1.0) / 2.0,
        }
    }

    /// Checks that focal lengths are positive and finite, the principal point finite, the size non-zero.
    pub fn validate(&self) -> Result<(), IntrinsicsError> {
        if self.width == 0 || self.height == 0 {
            return Err(IntrinsicsError::EmptyImage {
                width: self.width,
                height: self.height,
            });
        }
        let max = crate::limits::MAX_IMAGE_SIDE;
        if self.width > max || self.height > max {
            return Err(IntrinsicsError::TooLarge {
                width: self.width,
                height: self.height,
                max,
            });
        }
        check_intrinsic_values(self.fx, self.fy, self.cx, self.cy)
    }

    /// Projects a camera-frame point (metres) to pixels; `None` behind the camera.
    pub fn project(&self, point_in_camera: [f64; 3]) -> Option<[f64; 2]> {
        let [x, y, z] = point_in_camera;
        if z <= 1e-9 {
            return None;
        }
        Some([self.fx * x / z + self.cx, self.fy * y / z + self.cy])
    }

    /// Lifts a pixel with depth (metres, along z) into the camera frame.
    pub fn unproject(&self, pixel: [f64; 2], depth_m: f64) -> [f64; 3] {
        [
            (pixel[0] - self.cx) / self.fx * depth_m,
            (pixel[1] - self.cy) / self.fy * depth_m,
            depth_m,
        ]
    }

    /// The same camera for an image resized by `scale` (pixel-centre convention preserved).
    pub fn scaled(&self, scale: f64) -> Self {
        Self {
            width: ((self.width as f64) * scale).round().max(1.0) as u32,
            height: ((self.height as f64) * scale).round().max(1.0) as u32,
            fx: self.fx * scale,
            fy: self.fy * scale,
            cx: (self.cx + 0.5) * scale - 0.5,
            cy: (self.cy + 0.5) * scale - 0.5,
        }
    }
}

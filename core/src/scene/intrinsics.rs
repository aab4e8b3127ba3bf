//! Pinhole intrinsics given by hand: `"fx,fy,cx,cy"` on the command line or a small JSON file.
//!
//! A JSON file is either `{"fx": .., "fy": .., "cx": .., "cy": ..}` (optionally with `"width"`/`"height"`),
//! an episode's `camera` object (which has the same fields), or any object holding such a `"camera"` object
//! (e.g. a whole `episode.json`).

use std::path::{Path, PathBuf};

use crate::camera::PinholeCamera;

use super::SceneError;

/// Intrinsics before they are tied to an image: `size` is set when the source named one.
#[derive(Clone, Debug, PartialEq)]
pub struct Intrinsics {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// `[width, height]` the intrinsics were written for, when the source said so.
    pub size: Option<[u32; 2]>,
    /// The file the intrinsics came from (used in messages); `None` for values given inline.
    pub file: Option<PathBuf>,
}

impl From<PinholeCamera> for Intrinsics {
    fn from(c: PinholeCamera) -> Self {
        Self {
            fx: c.fx,
            fy: c.fy,
            cx: c.cx,
            cy: c.cy,
            size: Some([c.width, c.height]),
            file: None,
        }
    }
}

impl Intrinsics {
    /// Values given inline, for any image size.
    pub fn new(fx: f64, fy: f64, cx: f64, cy: f64) -> Self {
        Self {
            fx,
            fy,
            cx,
            cy,
            size: None,
            file: None,
        }
    }

    fn error(&self, message: String) -> SceneError {
        match &self.file {
            Some(path) => SceneError::Invalid {
                path: path.clone(),
                message: format!("intrinsics: {message}"),
            },
            None => SceneError::Intrinsics(message),
        }
    }

    /// Rejects zero, negative or non-finite focal lengths and negative or non-finite principal points.
    pub fn validate(&self) -> Result<(), SceneError> {
        for (name, value) in [("fx", self.fx), ("fy", self.fy)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(self.error(format!(
                    "{name} must be a finite positive number of pixels, got {value}"
                )));
            }
        }
        for (name, value) in [("cx", self.cx), ("cy", self.cy)] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(self.error(format!(
                    "{name} must be a finite non-negative number of pixels, got {value}"
                )));
            }
        }
        crate::camera::check_intrinsic_values(self.fx, self.fy, self.cx, self.cy)
            .map_err(|e| self.error(e.to_string()))?;
        if let Some([w, h]) = self.size {
            if w == 0 || h == 0 {
                return Err(self.error(format!("image size must be non-zero, got {w}x{h}")));
            }
        }
        Ok(())
    }

    /// Parses `"fx,fy,cx,cy"` (spaces allowed).
    pub fn parse_values(text: &str) -> Result<Self, SceneError> {
        let parts: Vec<&str> = text.split(',').map(str::trim).collect();
        if parts.len() != 4 {
            return Err(SceneError::Intrinsics(format!(
                "expected 4 comma-separated numbers fx,fy,cx,cy, got {} in {text:?}",
                parts.len()
            )));
        }
        let mut v = [0.0f64; 4];
        for ((slot, part), name) in v.iter_mut().zip(&parts).zip(["fx", "fy", "cx", "cy"]) {
            *slot = part.parse().map_err(|_| {
                SceneError::Intrinsics(format!(
                    "{name} {part:?} is not a number (in {text:?}, expected fx,fy,cx,cy)"
                ))
            })?;
        }
        let out = Self::new(v[0], v[1], v[2], v[3]);
        out.validate()?;
        Ok(out)
    }

    /// Parses an intrinsics JSON document; `path` is only used in messages.
    pub fn from_json_str(text: &str, path: &Path) -> Result<Self, SceneError> {
        let bad = |message: String| SceneError::Invalid {
            path: path.to_path_buf(),
            message: format!("intrinsics: {message}"),
        };
        let value: serde_json::Value =
            serde_json::from_str(text).map_err(|e| bad(format!("not valid JSON: {e}")))?;
        let top = value
            .as_object()
            .ok_or_else(|| bad("expected a JSON object with fx, fy, cx, cy".into()))?;
        let obj = match top.get("camera") {
            Some(serde_json::Value::Object(c)) => c,
            Some(_) => {
                return Err(bad(
                    "\"camera\" must be an object with fx, fy, cx, cy".into()
                ))
            }
            None => top,
        };
        let number = |name: &str| -> Result<f64, SceneError> {
            match obj.get(name) {
                None => Err(bad(format!("missing {name} (expected fx, fy, cx, cy)"))),
                Some(v) => v
                    .as_f64()
                    .ok_or_else(|| bad(format!("{name} must be a number, got {v}"))),
            }
        };
        let (fx, fy, cx, cy) = (number("fx")?, number("fy")?, number("cx")?, number("cy")?);
        let size = match (obj.get("width"), obj.get("height")) {
            (None, None) => None,
            (Some(w), Some(h)) => {
                let int = |name: &str, v: &serde_json::Value| -> Result<u32, SceneError> {
                    v.as_u64()
                        .and_then(|n| u32::try_from(n).ok())
                        .ok_or_else(|| {
                            bad(format!("{name} must be a non-negative integer, got {v}"))
                        })
                };
                Some([int("width", w)?, int("height", h)?])
            }
            _ => return Err(bad("give both width and height, or neither".into())),
        };
        let out = Self {
            fx,
            fy,
            cx,
            cy,
            size,
            file: Some(path.to_path_buf()),
        };
        out.validate()?;
        Ok(out)
    }

    /// Reads an intrinsics JSON file.
    pub fn read_json(path: &Path) -> Result<Self, SceneError> {
        let text = crate::limits::read_text(path).map_err(|source| SceneError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_json_str(&text, path)
    }

    /// Parses a command-line value: a JSON file (a path ending in `.json`, or any existing file) or
    /// `fx,fy,cx,cy`.
    pub fn parse_arg(arg: &str) -> Result<Self, SceneError> {
        let path = Path::new(arg);
        if arg.to_ascii_lowercase().ends_with(".json") || path.is_file() {
            return Self::read_json(path);
        }
        if !arg.contains(',') {
            return Err(SceneError::Intrinsics(format!(
                "{arg:?} is neither fx,fy,cx,cy nor an existing JSON file"
            )));
        }
        Self::parse_values(arg)
    }

    /// The camera for a `width`×`height` image; errors if the source named another size or the principal
    /// point lies outside the image (a common sign of values given in the wrong order).
    pub fn camera_for(&self, width: u32, height: u32) -> Result<PinholeCamera, SceneError> {
        self.validate()?;
        if let Some([w, h]) = self.size {
            if (w, h) != (width, height) {
                return Err(self.error(format!(
                    "written for a {w}x{h} image but the image is {width}x{height}"
                )));
            }
        }
        let (wf, hf) = (width as f64, height as f64);
        if self.cx > wf - 0.5 || self.cy > hf - 0.5 {
            return Err(self.error(format!(
                "principal point ({}, {}) lies outside the {width}x{height} image (expected fx,fy,cx,cy in that order)",
                self.cx, self.cy
            )));
        }
        let camera = PinholeCamera {
            width,
            height,
            fx: self.fx,
            fy: self.fy,
            cx: self.cx,
            cy: self.cy,
        };
        camera.validate().map_err(|e| self.error(e.to_string()))?;
        Ok(camera)
    }
}

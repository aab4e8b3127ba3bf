//! Opening your own scene from files that arrive as bytes: dropped on the window (web and native)
//! or picked with the browser's file picker ([`crate::web_files`]). One colour image, optionally a
//! depth PNG (16-bit, millimetres; its name contains `depth`) and intrinsics (`.json` as in an
//! episode's camera, or `fx,fy,cx,cy` text), become a loose-files scene without tracks.

use std::path::Path;

use lilac_core::scene::{decode_loose, DepthEncoding, Intrinsics};

/// A file given by the user: its name and contents.
#[derive(Clone, Debug)]
pub struct GivenFile {
    pub name: String,
    pub bytes: Vec<u8>,
}

/// The user's files sorted into the roles of a scene.
#[derive(Clone, Debug)]
pub struct SceneFiles<'a> {
    pub rgb: &'a GivenFile,
    pub depth: Option<&'a GivenFile>,
    pub intrinsics: Option<&'a GivenFile>,
}

fn extension(name: &str) -> String {
    Path::new(name)
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default()
}

/// Sorts files into colour, depth and intrinsics: images (`png`, `jpg`, `jpeg`, `ppm`) whose name
/// contains `depth` are depth, the other image is colour; `json` or `txt` is intrinsics.
pub fn sort_files(files: &[GivenFile]) -> Result<SceneFiles<'_>, String> {
    let mut rgb = Vec::new();
    let mut depth = Vec::new();
    let mut intrinsics = Vec::new();
    for f in files {
        let ext = extension(&f.name);
        match ext.as_str() {
            "png" | "jpg" | "jpeg" | "ppm" => {
                if f.name.to_ascii_lowercase().contains("depth") {
                    depth.push(f)
                } else {
                    rgb.push(f)
                }
            }
            "json" | "txt" => intrinsics.push(f),
            _ => {
                return Err(format!(
                    "{}: not an image, a depth PNG or intrinsics",
                    f.name
                ))
            }
        }
    }
    let rgb = one(rgb, "colour image")?
        .ok_or("no colour image among the files (a depth image's name contains \"depth\")")?;
    Ok(SceneFiles {
        rgb,
        depth: one(depth, "depth image")?,
        intrinsics: one(intrinsics, "intrinsics file")?,
    })
}

fn one<'a>(v: Vec<&'a GivenFile>, what: &str) -> Result<Option<&'a GivenFile>, String> {
    match v.len() {
        0 | 1 => Ok(v.first().copied()),
        _ => Err(format!(
            "give one {what} at a time (got {})",
            v.iter()
                .map(|f| f.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        )),
    }
}

/// Decodes the files into a scene (depth as 16-bit PNG in millimetres).
pub fn decode_scene(files: &SceneFiles<'_>) -> anyhow::Result<lilac_core::scene::Scene> {
    let intrinsics = match files.intrinsics {
        Some(f) => {
            let text = std::str::from_utf8(&f.bytes)
                .map_err(|_| anyhow::anyhow!("{}: not text", f.name))?;
            Some(if extension(&f.name) == "json" {
                Intrinsics::from_json_str(text, Path::new(&f.name))?
            } else {
                Intrinsics::parse_values(text.trim())?
            })
        }
        None => None,
    };
    let encoding = DepthEncoding::from_name("png16", None)?;
    let depth_path = files.depth.map(|d| Path::new(&d.name));
    Ok(decode_loose(
        &files.rgb.bytes,
        Path::new(&files.rgb.name),
        files
            .depth
            .zip(depth_path)
            .map(|(d, p)| (d.bytes.as_slice(), p, encoding)),
        intrinsics,
    )?)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn png(w: u32, h: u32) -> Vec<u8> {
        let img = image::RgbImage::from_fn(w, h, |x, y| image::Rgb([x as u8, y as u8, 90]));
        let mut out = std::io::Cursor::new(Vec::new());
        img.write_to(&mut out, image::ImageFormat::Png).unwrap();
        out.into_inner()
    }

    fn file(name: &str, bytes: Vec<u8>) -> GivenFile {
        GivenFile {
            name: name.into(),
            bytes,
        }
    }

    #[test]
    fn files_are_sorted_by_name_and_decoded() {
        let files = vec![
            file("kitchen.png", png(32, 24)),
            file("cam.txt", b"30,30,16,12".to_vec()),
        ];
        let sorted = sort_files(&files).unwrap();
        assert_eq!(sorted.rgb.name, "kitchen.png");
        assert!(sorted.depth.is_none());
        let scene = decode_scene(&sorted).unwrap();
        assert_eq!((scene.rgb.width(), scene.rgb.height()), (32, 24));
        assert_eq!(scene.camera.fx, 30.0);
        assert_eq!(scene.name, "kitchen");
    }

    #[test]
    fn bad_file_sets_are_refused_with_a_reason() {
        let err = |files: Vec<GivenFile>| sort_files(&files).map(|_| ()).unwrap_err();
        assert!(err(vec![file("notes.pdf", vec![])]).contains("notes.pdf"));
        assert!(err(vec![file("a-depth.png", vec![])]).contains("no colour image"));
        assert!(err(vec![file("a.png", vec![]), file("b.png", vec![])]).contains("one colour"));
        // Not an image at all: a decoding error, never a panic.
        let files = vec![file("x.png", b"not a png".to_vec())];
        assert!(decode_scene(&sort_files(&files).unwrap()).is_err());
    }
}

//! Bounds on what input files may hold, applied where data enters (format, session, scene loaders).
//!
//! - Pixel coordinates (tracks, boxes, arrows, principal points) must lie within
//!   ±[`MAX_ABS_PIXEL`]: every image the project reads is far smaller, and larger finite values
//!   overflow integer pixel arithmetic downstream (a window around `round(x) as i64`).
//! - Files named by a set (`episode.json`'s `image`/`depth`, `dataset.json`'s episode ids) must stay
//!   inside the set's folder ([`resolve_inside`]): no absolute paths, no `..`, no symlink out.
//! - Every file is read with a size cap and must be a regular file ([`read_capped`]), so a device
//!   that never ends (the zero device) is an error instead of unbounded memory.

use std::io::Read;
use std::path::{Component, Path, PathBuf};

/// Largest magnitude accepted for any pixel coordinate.
pub const MAX_ABS_PIXEL: f64 = 1.0e6;

/// Largest image side (pixels) a camera or image may have.
pub const MAX_IMAGE_SIDE: u32 = 1 << 15;

/// Largest input file read whole (images, depth maps, JSON): 512 MiB.
pub const MAX_FILE_BYTES: u64 = 512 << 20;

/// Whether `v` is a finite pixel coordinate within ±[`MAX_ABS_PIXEL`].
pub fn pixel_ok(v: f64) -> bool {
    v.is_finite() && v.abs() <= MAX_ABS_PIXEL
}

/// Reads a regular file of at most `max_bytes` bytes. Devices, pipes and folders are refused
/// (`InvalidInput`), as are larger files (`FileTooLarge`); the read itself stops at the cap, so a
/// file that grows while being read cannot take more.
pub fn read_capped(path: &Path, max_bytes: u64) -> std::io::Result<Vec<u8>> {
    let file = std::fs::File::open(path)?;
    let meta = file.metadata()?;
    if !meta.is_file() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "not a regular file",
        ));
    }
    if meta.len() > max_bytes {
        return Err(too_large(meta.len(), max_bytes));
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    file.take(max_bytes + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > max_bytes {
        return Err(too_large(bytes.len() as u64, max_bytes));
    }
    Ok(bytes)
}

fn too_large(len: u64, max_bytes: u64) -> std::io::Error {
    std::io::Error::new(
        std::io::ErrorKind::FileTooLarge,
        format!("file is {len} bytes, more than the {max_bytes}-byte limit"),
    )
}

/// [`read_capped`] with [`MAX_FILE_BYTES`], as UTF-8 text.
pub fn read_text(path: &Path) -> std::io::Result<String> {
    let bytes = read_capped(path, MAX_FILE_BYTES)?;
    String::from_utf8(bytes)
        .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidData, e.to_string()))
}

/// Checks a relative file name from a set's metadata without touching the disk: non-empty, not
/// absolute, no `..`. The message says what is wrong (the caller names the file and the field).
pub fn check_relative_name(name: &str) -> Result<(), String> {
    if name.is_empty() {
        return Err("is empty".into());
    }
    let p = Path::new(name);
    for c in p.components() {
        match c {
            Component::Normal(_) | Component::CurDir => {}
            Component::ParentDir => {
                return Err(format!(
                    "{name:?} uses \"..\": files must lie inside the set's folder, not outside it"
                ))
            }
            Component::RootDir | Component::Prefix(_) => {
                return Err(format!(
                    "{name:?} is an absolute path: files must be named relative to the episode folder, not outside it"
                ))
            }
        }
    }
    Ok(())
}

/// `root/name` after [`check_relative_name`]; where the file exists, its real path (symlinks
/// resolved) must also lie inside `root`'s real path.
pub fn resolve_inside(root: &Path, name: &str) -> Result<PathBuf, String> {
    check_relative_name(name)?;
    let joined = root.join(name);
    if let (Ok(real), Ok(real_root)) = (joined.canonicalize(), root.canonicalize()) {
        if !real.starts_with(&real_root) {
            return Err(format!(
                "{name:?} resolves to {}, outside the set's folder",
                real.display()
            ));
        }
    }
    Ok(joined)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_names() {
        assert!(check_relative_name("rgb.png").is_ok());
        assert!(check_relative_name("./sub/rgb.png").is_ok());
        assert!(check_relative_name("").is_err());
        assert!(check_relative_name("../x.png").unwrap_err().contains(".."));
        assert!(check_relative_name("a/../../x.png").is_err());
        assert!(check_relative_name("/dev/zero")
            .unwrap_err()
            .contains("absolute"));
    }

    #[test]
    fn pixel_bounds() {
        assert!(pixel_ok(0.0) && pixel_ok(-1e6) && pixel_ok(1e6));
        assert!(!pixel_ok(1e19) && !pixel_ok(f64::NAN) && !pixel_ok(f64::INFINITY));
    }

    #[cfg(unix)]
    #[test]
    fn devices_and_large_files_are_refused() {
        let e = read_capped(Path::new("/dev/zero"), 1024).unwrap_err();
        assert!(e.to_string().contains("not a regular file"), "{e}");
        let dir = std::env::temp_dir().join(format!("lilac-limits-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("big.bin");
        std::fs::write(&f, [0u8; 100]).unwrap();
        assert_eq!(read_capped(&f, 100).unwrap().len(), 100);
        let e = read_capped(&f, 99).unwrap_err();
        assert!(e.to_string().contains("99-byte limit"), "{e}");
    }
}

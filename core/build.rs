//! Embeds the shipped refiner checkpoint (`assets/models/detok.safetensors`) as byte planes (see
//! `src/byte_planes.rs`): the binary, and the web build's download, compress better; the crate joins
//! the planes back into the file's exact bytes on first use.

#[allow(dead_code)]
#[path = "src/byte_planes.rs"]
mod byte_planes;

use std::path::PathBuf;

/// The refiner's weights are f32: four bytes an element.
const DETOK_PLANES: usize = 4;

fn main() {
    let manifest =
        PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap_or_else(|_| ".".into()));
    let src = manifest.join("../assets/models/detok.safetensors");
    println!("cargo:rerun-if-changed={}", src.display());
    println!("cargo:rerun-if-changed=src/byte_planes.rs");
    let bytes = match std::fs::read(&src) {
        Ok(b) => b,
        Err(e) => panic!("cannot read {}: {e}", src.display()),
    };
    let out = PathBuf::from(std::env::var("OUT_DIR").unwrap_or_else(|_| ".".into()))
        .join("detok.safetensors.planes");
    if let Err(e) = std::fs::write(&out, byte_planes::split_safetensors(&bytes, DETOK_PLANES)) {
        panic!("cannot write {}: {e}", out.display());
    }
}

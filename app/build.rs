//! Embeds the bundled default scenes (`assets/default-set`) into the binary, so the app (native and
//! web) opens on them with no filesystem assumptions.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

fn collect(dir: &Path, root: &Path, out: &mut Vec<(String, PathBuf)>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let mut entries: Vec<_> = entries.flatten().map(|e| e.path()).collect();
    entries.sort();
    for path in entries {
        if path.is_dir() {
            collect(&path, root, out);
        } else if let Ok(rel) = path.strip_prefix(root) {
            let rel = rel.to_string_lossy().replace('\\', "/");
            out.push((rel, path.clone()));
        }
    }
}

fn main() {
    let manifest =
        PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap_or_else(|_| ".".into()));
    let assets = manifest.join("..").join("assets");
    let set = assets.join("default-set");
    println!("cargo:rerun-if-changed={}", set.display());
    let mut files = Vec::new();
    collect(&set, &set, &mut files);
    for (_, p) in &files {
        println!("cargo:rerun-if-changed={}", p.display());
    }
    let mut code = String::from("/// Files of `assets/default-set`, relative path and bytes.\npub static DEFAULT_SET: &[(&str, &[u8])] = &[\n");
    for (rel, path) in &files {
        let _ = writeln!(
            code,
            "    ({rel:?}, include_bytes!({:?})),",
            path.canonicalize().unwrap_or(path.clone())
        );
    }
    code.push_str("];\n");
    let model = assets.join("models").join("lilac-small.safetensors");
    println!("cargo:rerun-if-changed={}", model.display());
    if model.exists() {
        let _ = writeln!(code, "/// The bundled default flow checkpoint.\npub static DEFAULT_FLOW_MODEL: Option<&[u8]> = Some(include_bytes!({:?}));", model.canonicalize().unwrap_or(model.clone()));
    } else {
        code.push_str("/// The bundled default flow checkpoint (absent in this build).\npub static DEFAULT_FLOW_MODEL: Option<&[u8]> = None;\n");
    }
    let out = PathBuf::from(std::env::var("OUT_DIR").unwrap_or_else(|_| ".".into()))
        .join("default_assets.rs");
    if let Err(e) = std::fs::write(&out, code) {
        panic!("cannot write {}: {e}", out.display());
    }
}

//! Embeds the bundled default scenes (`assets/default-set`) and the flow checkpoint into the binary,
//! so the app (native and web) opens on them with no filesystem assumptions. The checkpoint is
//! embedded as byte planes (`core/src/byte_planes.rs`: it compresses better in the web download) and
//! joined back into the file's exact bytes when the app first asks for it. A web build with
//! `LILAC_FLOW_MODEL_URL` set downloads the checkpoint from there instead (`src/web_models.rs`).

#[allow(dead_code)]
#[path = "../core/src/byte_planes.rs"]
mod byte_planes;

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
    println!("cargo:rerun-if-changed=../core/src/byte_planes.rs");
    println!("cargo:rerun-if-env-changed=LILAC_FLOW_MODEL_URL");
    let out_dir = PathBuf::from(std::env::var("OUT_DIR").unwrap_or_else(|_| ".".into()));
    // A web build may fetch the checkpoint instead (`app/src/web_models.rs`): scripts/build-web.sh
    // writes it beside the page and names it here, relative to the page.
    let fetched_url = std::env::var("LILAC_FLOW_MODEL_URL")
        .ok()
        .filter(|url| !url.is_empty())
        .filter(|_| std::env::var("CARGO_CFG_TARGET_ARCH").as_deref() == Ok("wasm32"));
    match &fetched_url {
        Some(url) => {
            let _ = writeln!(code, "/// The bundled flow checkpoint's byte planes (two) are downloaded from here, relative to the page.\npub static DEFAULT_FLOW_MODEL_URL: Option<(&str, usize)> = Some(({url:?}, 2));");
        }
        None => code.push_str("/// The bundled flow checkpoint is embedded (not downloaded).\npub static DEFAULT_FLOW_MODEL_URL: Option<(&str, usize)> = None;\n"),
    }
    match std::fs::read(&model).ok().filter(|_| fetched_url.is_none()) {
        Some(bytes) => {
            // The flow checkpoint's weights are f16: two planes.
            let planes = out_dir.join("lilac-small.safetensors.planes");
            if let Err(e) = std::fs::write(&planes, byte_planes::split_safetensors(&bytes, 2)) {
                panic!("cannot write {}: {e}", planes.display());
            }
            let _ = writeln!(code, "/// The bundled default flow checkpoint, as two byte planes.\npub static DEFAULT_FLOW_MODEL_PLANES: Option<(&[u8], usize)> = Some((include_bytes!({planes:?}), 2));");
        }
        None => {
            code.push_str("/// The bundled default flow checkpoint (absent in this build, or downloaded).\npub static DEFAULT_FLOW_MODEL_PLANES: Option<(&[u8], usize)> = None;\n");
        }
    }
    let out = out_dir.join("default_assets.rs");
    if let Err(e) = std::fs::write(&out, code) {
        panic!("cannot write {}: {e}", out.display());
    }
}

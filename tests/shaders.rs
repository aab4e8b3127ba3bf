//! Parses and validates every WGSL shader in `shaders/` with naga, and checks the
//! WebGL2 constraints the web build relies on: no compute stages and no storage
//! buffers reachable from vertex entry points.

use std::path::{Path, PathBuf};

fn shader_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../shaders")
}

fn wgsl_files() -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(shader_dir())
        .expect("shaders/ folder is readable")
        .map(|entry| entry.expect("directory entry").path())
        .filter(|path| path.extension().is_some_and(|ext| ext == "wgsl"))
        .collect();
    files.sort();
    files
}

fn parse_and_validate(path: &Path) -> (naga::Module, naga::valid::ModuleInfo) {
    let source = std::fs::read_to_string(path).expect("shader is readable");
    let module = naga::front::wgsl::parse_str(&source).unwrap_or_else(|err| {
        panic!(
            "{}: WGSL parse error:\n{}",
            path.display(),
            err.emit_to_string_with_path(&source, &path.display().to_string())
        )
    });
    let info = naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::default(),
    )
    .validate(&module)
    .unwrap_or_else(|err| panic!("{}: validation error: {err:?}", path.display()));
    (module, info)
}

#[test]
fn shader_folder_holds_the_renderer_shaders() {
    let names: Vec<String> = wgsl_files()
        .iter()
        .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        .collect();
    for expected in [
        "point_cloud.wgsl",
        "lines.wgsl",
        "mesh.wgsl",
        "composite.wgsl",
    ] {
        assert!(
            names.iter().any(|n| n == expected),
            "missing shaders/{expected}; found {names:?}"
        );
    }
}

#[test]
fn every_shader_parses_and_validates() {
    let files = wgsl_files();
    assert!(
        !files.is_empty(),
        "no .wgsl files in {}",
        shader_dir().display()
    );
    for path in &files {
        let (module, _info) = parse_and_validate(path);
        assert!(
            module
                .entry_points
                .iter()
                .any(|ep| ep.stage == naga::ShaderStage::Vertex),
            "{}: no vertex entry point",
            path.display()
        );
    }
}

#[test]
fn shaders_are_webgl2_compatible() {
    for path in &wgsl_files() {
        let (module, info) = parse_and_validate(path);
        for (index, entry_point) in module.entry_points.iter().enumerate() {
            assert!(
                matches!(
                    entry_point.stage,
                    naga::ShaderStage::Vertex | naga::ShaderStage::Fragment
                ),
                "{}: entry point `{}` is a {:?} stage; WebGL2 has only vertex and fragment stages",
                path.display(),
                entry_point.name,
                entry_point.stage
            );
            if entry_point.stage != naga::ShaderStage::Vertex {
                continue;
            }
            let function_info = info.get_entry_point(index);
            for (handle, global) in module.global_variables.iter() {
                let used = !function_info[handle].is_empty();
                let is_storage = matches!(global.space, naga::AddressSpace::Storage { .. });
                assert!(
                    !(used && is_storage),
                    "{}: vertex entry point `{}` uses storage buffer `{}`; WebGL2 has no storage buffers in vertex shaders",
                    path.display(),
                    entry_point.name,
                    global.name.as_deref().unwrap_or("?")
                );
            }
        }
    }
}

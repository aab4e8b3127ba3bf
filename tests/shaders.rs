//! Parses and validates every WGSL shader in `shaders/` with naga, as the renderers compile it
//! (`lilac_studio::render::shader`: the 3D shaders with `frame.wgsl` prepended), and checks the
//! WebGL2 constraints the web build relies on: no compute stages and no storage buffers reachable
//! from vertex entry points.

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

fn parse_and_validate(name: &str, source: &str) -> (naga::Module, naga::valid::ModuleInfo) {
    let module = naga::front::wgsl::parse_str(source).unwrap_or_else(|err| {
        panic!(
            "{name}: WGSL parse error:\n{}",
            err.emit_to_string_with_path(source, name)
        )
    });
    let info = naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::default(),
    )
    .validate(&module)
    .unwrap_or_else(|err| panic!("{name}: validation error: {err:?}"));
    (module, info)
}

/// The sources the pipelines compile.
fn compiled_sources() -> &'static [(&'static str, &'static str)] {
    &lilac_studio::render::shader::ALL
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
fn every_shader_file_is_compiled_by_a_pipeline() {
    let files = wgsl_files();
    assert!(
        !files.is_empty(),
        "no .wgsl files in {}",
        shader_dir().display()
    );
    for path in &files {
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
        let name = name.as_deref().unwrap_or("?");
        let source = std::fs::read_to_string(path).expect("shader is readable");
        if name == "frame.wgsl" {
            assert_eq!(source, lilac_studio::render::shader::FRAME);
            // The shared block alone is a valid module too.
            parse_and_validate(name, &source);
            continue;
        }
        let compiled = compiled_sources()
            .iter()
            .find(|(n, _)| *n == name)
            .unwrap_or_else(|| panic!("shaders/{name} is not compiled by any pipeline"));
        assert!(
            compiled.1.ends_with(&source),
            "{name}: the compiled source does not end with the file's text"
        );
    }
}

#[test]
fn every_shader_parses_and_validates() {
    for (name, source) in compiled_sources() {
        let (module, _info) = parse_and_validate(name, source);
        assert!(
            module
                .entry_points
                .iter()
                .any(|ep| ep.stage == naga::ShaderStage::Vertex),
            "{name}: no vertex entry point"
        );
    }
}

#[test]
fn shaders_are_webgl2_compatible() {
    for (name, source) in compiled_sources() {
        let (module, info) = parse_and_validate(name, source);
        for (index, entry_point) in module.entry_points.iter().enumerate() {
            assert!(
                matches!(
                    entry_point.stage,
                    naga::ShaderStage::Vertex | naga::ShaderStage::Fragment
                ),
                "{name}: entry point `{}` is a {:?} stage; WebGL2 has only vertex and fragment stages",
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
                    "{name}: vertex entry point `{}` uses storage buffer `{}`; WebGL2 has no storage buffers in vertex shaders",
                    entry_point.name,
                    global.name.as_deref().unwrap_or("?")
                );
            }
        }
    }
}

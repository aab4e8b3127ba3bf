//! `lilac-studio`: the LILAC Studio app, native and web entry points.

#![cfg_attr(not(debug_assertions), windows_subsystem = "windows")]

#[cfg(not(target_arch = "wasm32"))]
fn main() -> anyhow::Result<()> {
    // Before any thread exists: the flow model's batch-1 kernels run fastest on one thread.
    lilac_core::compute::single_thread_kernels_by_default();
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    let args = lilac_studio::cli::StudioArgs::from_env()?;
    if let Some(set) = &args.bench_open {
        let report = lilac_studio::bench_open::run_open_bench(set, args.bench_visits)?;
        println!("{report}");
        return Ok(());
    }
    if let Some(drags) = args.bench_drag {
        let report = lilac_studio::bench_drag::run_drag_bench(drags)?;
        println!("{report}");
        return Ok(());
    }
    if let Some(points) = args.bench_view_points {
        let report = lilac_studio::bench::run_view_bench(points, args.bench_frames)?;
        println!("{report}");
        return Ok(());
    }
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("LILAC Studio")
            .with_inner_size([1400.0, 860.0])
            .with_min_inner_size([800.0, 500.0]),
        renderer: eframe::Renderer::Wgpu,
        wgpu_options: lilac_studio::renderer::wgpu_configuration(
            lilac_studio::renderer::RendererChoice::Auto,
        ),
        ..Default::default()
    };
    let open_path = args.path.clone();
    let loose = args.loose.clone();
    eframe::run_native(
        "LILAC Studio",
        options,
        Box::new(move |cc| {
            let mut app = lilac_studio::StudioApp::new(cc, open_path);
            if let Some(l) = &loose {
                app.open_loose(l);
            }
            Ok(Box::new(app))
        }),
    )
    .map_err(|e| anyhow::anyhow!("cannot start the window: {e}"))
}

#[cfg(target_arch = "wasm32")]
fn main() {
    use wasm_bindgen::JsCast as _;
    eframe::WebLogger::init(log::LevelFilter::Warn).ok();
    let query = lilac_studio::web_hooks::url_query();
    let renderer = lilac_studio::renderer::RendererChoice::from_query(&query).unwrap_or_else(|e| {
        log::warn!("{e}; choosing automatically");
        lilac_studio::renderer::RendererChoice::Auto
    });
    let web_options = eframe::WebOptions {
        wgpu_options: lilac_studio::renderer::wgpu_configuration(renderer),
        ..Default::default()
    };
    wasm_bindgen_futures::spawn_local(async {
        let Some(document) = web_sys::window().and_then(|w| w.document()) else {
            log::error!("no document");
            return;
        };
        let Some(canvas) = document
            .get_element_by_id("lilac_canvas")
            .and_then(|e| e.dyn_into::<web_sys::HtmlCanvasElement>().ok())
        else {
            log::error!("no <canvas id=\"lilac_canvas\">");
            return;
        };
        let result = eframe::WebRunner::new()
            .start(
                canvas,
                web_options,
                Box::new(|cc| Ok(Box::new(lilac_studio::StudioApp::new(cc, None)))),
            )
            .await;
        if let Err(e) = result {
            log::error!("failed to start LILAC Studio: {e:?}");
        }
    });
}

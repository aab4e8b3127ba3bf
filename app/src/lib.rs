//! LILAC Studio: the egui/eframe app over `lilac_core`.

pub mod app;
pub mod bench;
#[cfg(not(target_arch = "wasm32"))]
pub mod bench_drag;
#[cfg(not(target_arch = "wasm32"))]
pub mod bench_open;
pub mod catalog;
pub mod cli;
pub mod dropped_files;
pub mod editor;
pub mod flow_worker;
pub mod image_view;
pub mod inspect;
pub mod kiosk;
pub mod panels;
pub mod pick;
pub mod render;
pub mod renderer;
pub mod scene3d;
#[cfg(not(target_arch = "wasm32"))]
pub mod session_writer;
pub mod sessions;
pub mod theme;
pub mod trajectory_export;
pub mod view3d;
#[cfg(target_arch = "wasm32")]
pub mod web_files;
pub mod web_hooks;
#[cfg(target_arch = "wasm32")]
pub mod web_models;
#[cfg(target_arch = "wasm32")]
pub mod web_storage;

pub use app::StudioApp;

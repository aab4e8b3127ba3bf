//! The app's panels, one file each, in the order the window shows them. Each is a `*_ui`
//! function over [`StudioApp`](crate::StudioApp) that draws and reads widgets, nothing more: the
//! logic it triggers lives in [`crate::app`] (select, flow, record), colours in [`crate::theme`].
//! Panels that edit the episode return [`Change`](crate::sessions::Change)s, which
//! `StudioApp::record` applies once per frame.
//!
//! - [`menu`]: File and View menus;
//! - [`dialogs`]: the error banner and the Open / Save-session-as windows;
//! - [`episode_list`]: the left list of episodes;
//! - [`inspector`]: the episode's instruction, arrow, error label and notes (right);
//! - [`ask`]: "Ask MLLM" under the inspector, and its settings window;
//! - [`flow`]: the flow predictions and their ADE (right);
//! - [`track`]: the selected track's per-step 2D and 3D positions (right);
//! - [`robot`]: the trajectory, the robot's plan and the export buttons (right);
//! - [`joints`]: the joint panel of the current step (a window, View → Joint panel);
//! - [`central`]: the image view beside the 3D view;
//! - [`step_bar`]: play / pause and the step slider (bottom);
//! - [`shortcuts`]: undo / redo keys;
//! - [`labelling`]: the labelling mode's queue bar, key settings and dialogs (bottom);
//! - [`stats`]: the label statistics window (the paper's table and a bar chart);
//! - [`suspicion`]: the MLLM arrow's suspicion and its suggested correction (right);
//! - [`rerun`]: the Record / Stream to Rerun window (native, feature `rerun`);
//! - [`kiosk`]: the kiosk screen that replaces all of the above in kiosk mode (`?kiosk`).

pub mod ask;
pub mod central;
pub mod dialogs;
pub mod episode_list;
pub mod flow;
pub mod inspector;
pub mod joints;
pub mod kiosk;
pub mod labelling;
pub mod menu;
#[cfg(all(feature = "rerun", not(target_arch = "wasm32")))]
pub mod rerun;
pub mod robot;
pub mod shortcuts;
pub mod stats;
pub mod step_bar;
pub mod suspicion;
pub mod track;

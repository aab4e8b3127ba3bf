//! Opening the user's own scene from files dropped on the window or picked in the browser
//! (sorted and decoded by [`crate::dropped_files`]), and the web build's downloads.

use super::StudioApp;
use crate::catalog::Catalog;
use crate::dropped_files::{decode_scene, sort_files, GivenFile};

impl StudioApp {
    /// Opens the files dropped on the window this frame, or picked in the browser's file picker.
    pub fn open_user_files(&mut self, ctx: &egui::Context) {
        let dropped = ctx.input(|i| i.raw.dropped_files.clone());
        if !dropped.is_empty() {
            // On the web the contents arrive asynchronously, with the picker's files.
            #[cfg(target_arch = "wasm32")]
            crate::web_files::read_dropped(dropped);
            #[cfg(not(target_arch = "wasm32"))]
            {
                let mut files = Vec::new();
                for d in dropped {
                    let name = d
                        .path()
                        .file_name()
                        .map(|n| n.to_string_lossy().into_owned())
                        .unwrap_or_default();
                    match d.bytes() {
                        Ok(bytes) => files.push(GivenFile { name, bytes }),
                        Err(e) => {
                            self.errors.push(format!("cannot read {name}: {e}"));
                            return;
                        }
                    }
                }
                self.open_given_files(&files);
            }
        }
        #[cfg(target_arch = "wasm32")]
        match crate::web_files::take_picked() {
            Some(Ok(files)) if !files.is_empty() => self.open_given_files(&files),
            Some(Err(e)) => self.errors.push(e),
            _ => {}
        }
    }

    /// Opens a colour image (with optional depth PNG and intrinsics) as a loose-files scene.
    pub fn open_given_files(&mut self, files: &[GivenFile]) {
        let sorted = match sort_files(files) {
            Ok(s) => s,
            Err(e) => {
                self.errors.push(format!("cannot open the files: {e}"));
                return;
            }
        };
        match decode_scene(&sorted) {
            Ok(scene) => {
                let catalog = Catalog::from_loose_scene(
                    scene,
                    std::path::Path::new(&sorted.rgb.name),
                    sorted.depth.map(|d| d.name.clone()),
                );
                self.set_catalog(catalog);
            }
            Err(e) => self
                .errors
                .push(format!("cannot open {}: {e:#}", sorted.rgb.name)),
        }
    }

    /// Offers the session as a download (web); says what happened in the status line.
    #[cfg(target_arch = "wasm32")]
    pub fn download_session(&mut self) {
        self.status = match crate::web_files::download(
            "lilac-session.json",
            "application/json",
            &self.sessions.to_json_string(),
        ) {
            Ok(()) => "session downloaded as lilac-session.json".into(),
            Err(e) => format!("cannot download the session: {e}"),
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::app::PersistedState;
    use crate::sessions::SessionStore;

    #[test]
    fn given_files_open_as_a_scene_and_bad_ones_give_a_message() {
        let path =
            std::env::temp_dir().join(format!("lilac-files-session-{}.json", std::process::id()));
        let mut app = StudioApp::with_state(PersistedState::default(), SessionStore::open(&path));
        let img = image::RgbImage::from_fn(20, 10, |x, _| image::Rgb([x as u8 * 10, 0, 0]));
        let mut png = std::io::Cursor::new(Vec::new());
        img.write_to(&mut png, image::ImageFormat::Png).unwrap();
        app.open_given_files(&[GivenFile {
            name: "mine.png".into(),
            bytes: png.into_inner(),
        }]);
        assert!(app.errors.is_empty(), "{:?}", app.errors);
        let cur = app.current.as_ref().expect("the scene opened");
        assert_eq!(cur.loaded.episode.id, "mine");
        assert_eq!(cur.rgb.width(), 20);
        app.open_given_files(&[GivenFile {
            name: "broken.png".into(),
            bytes: vec![1, 2, 3],
        }]);
        assert_eq!(app.errors.len(), 1);
        // The scene on screen stays.
        assert_eq!(
            app.current.as_ref().map(|c| c.loaded.episode.id.as_str()),
            Some("mine")
        );
    }
}

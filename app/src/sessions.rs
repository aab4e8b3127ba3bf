//! Where the app keeps the user's work: a session file under `sessions/` natively (saved atomically
//! after every edit, written off the UI thread by [`crate::session_writer::SessionWriter`]), the
//! browser's IndexedDB on the web (see [`crate::web_storage`]; a session
//! left in local storage by older builds is read when IndexedDB holds none).

#[cfg(not(target_arch = "wasm32"))]
use lilac_core::session::SessionFile;
use lilac_core::session::{EditKind as SessionEditKind, Session};

use crate::editor::{Edit, EditKind};

/// Storage key of the session on the web.
pub const WEB_STORAGE_KEY: &str = "lilac-session";

/// The session and where it is saved.
pub struct SessionStore {
    #[cfg(not(target_arch = "wasm32"))]
    file: SessionFile,
    #[cfg(not(target_arch = "wasm32"))]
    writer: crate::session_writer::SessionWriter,
    #[cfg(target_arch = "wasm32")]
    session: Session,
    #[cfg(target_arch = "wasm32")]
    idb: crate::web_storage::IdbSessions,
    /// The stored session from IndexedDB was looked at (web).
    #[cfg(target_arch = "wasm32")]
    idb_read_applied: bool,
    /// [`Self::last_error`] is the store's error (cleared when a write succeeds).
    #[cfg(target_arch = "wasm32")]
    idb_error_shown: bool,
    /// The last save error, shown in the UI until a save succeeds.
    pub last_error: Option<String>,
    /// Number of successful saves (for the status line and tests).
    pub saves: u64,
}

/// Maps an editor edit to the session's edit kind.
pub fn session_kind(kind: EditKind) -> SessionEditKind {
    match kind {
        EditKind::MoveStart => SessionEditKind::MoveStart,
        EditKind::MoveEnd => SessionEditKind::MoveEnd,
        EditKind::Nudge => SessionEditKind::Translate,
        EditKind::Draw => SessionEditKind::Draw,
        EditKind::Reset => SessionEditKind::ResetToMllm,
        EditKind::Delete => SessionEditKind::Delete,
        EditKind::Ask => SessionEditKind::AskMllm,
        EditKind::Suggestion => SessionEditKind::AcceptSuggestion,
        EditKind::MoveBox => SessionEditKind::MoveBox,
        EditKind::ResizeBox => SessionEditKind::ResizeBox,
    }
}

impl SessionStore {
    /// The default session natively: `$LILAC_SESSION` or `sessions/session.json`.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn open_default() -> Self {
        let path = std::env::var_os("LILAC_SESSION")
            .map(std::path::PathBuf::from)
            .unwrap_or_else(|| {
                std::path::PathBuf::from(lilac_core::session::DEFAULT_SESSION_DIR)
                    .join("session.json")
            });
        Self::open(&path)
    }

    /// Opens a session file; a file that cannot be read is reported and never overwritten.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn open(path: &std::path::Path) -> Self {
        let file = SessionFile::open(path);
        let last_error = file
            .load_error()
            .map(|e| format!("{e} — edits are kept in memory only; use Save session as…"));
        Self {
            file,
            writer: crate::session_writer::SessionWriter::new(),
            last_error,
            saves: 0,
        }
    }

    /// The session kept in the browser: local storage's JSON text (older builds) until IndexedDB's
    /// is read (see [`Self::poll`]), or a new one.
    #[cfg(target_arch = "wasm32")]
    pub fn from_web_storage(text: Option<String>) -> Self {
        let mut last_error = None;
        let session = match text {
            Some(t) => match Session::from_json_str(&t, std::path::Path::new("local storage")) {
                Ok(s) => s,
                Err(e) => {
                    last_error = Some(e.to_string());
                    Session::new()
                }
            },
            None => Session::new(),
        };
        Self {
            session,
            idb: crate::web_storage::IdbSessions::open(),
            idb_read_applied: false,
            idb_error_shown: false,
            last_error,
            saves: 0,
        }
    }

    /// Takes in what the browser's store finished since the last frame (web; nothing natively):
    /// the stored session once read (returns true when it replaced the one on screen), and the
    /// outcome of writes (a full store sets [`Self::last_error`], a later success clears it).
    pub fn poll(&mut self) -> bool {
        #[cfg(target_arch = "wasm32")]
        {
            let status = self.idb.status();
            let mut replaced = false;
            if !self.idb_read_applied {
                if let Some(loaded) = &status.loaded {
                    self.idb_read_applied = true;
                    match loaded {
                        Ok(Some(text)) if self.saves == 0 => {
                            match Session::from_json_str(text, std::path::Path::new("IndexedDB")) {
                                Ok(s) => {
                                    self.session = s;
                                    replaced = true;
                                }
                                Err(e) => self.last_error = Some(e.to_string()),
                            }
                        }
                        // An edit came first: that session (with the older one's entries read
                        // from local storage) is the one written next.
                        Ok(Some(_)) => log::warn!("an edit came before the stored session was read; keeping the edited one"),
                        Ok(None) | Err(_) => {}
                    }
                }
            }
            if let Some(e) = status.error {
                self.last_error = Some(e);
                self.idb_error_shown = true;
            } else if self.idb_error_shown {
                // A write succeeded since.
                self.last_error = None;
                self.idb_error_shown = false;
            }
            replaced
        }
        #[cfg(not(target_arch = "wasm32"))]
        {
            let outcomes = self.writer.poll();
            self.apply_outcomes(outcomes);
            false
        }
    }

    /// Counts finished writes and shows (or clears) the save error.
    #[cfg(not(target_arch = "wasm32"))]
    fn apply_outcomes(
        &mut self,
        outcomes: Vec<(u64, Result<(), lilac_core::session::SessionError>)>,
    ) {
        for (covered, result) in outcomes {
            match result {
                Ok(()) => {
                    self.saves += covered;
                    if self.file.load_error().is_none() {
                        self.last_error = None;
                    }
                }
                Err(e) => self.last_error = Some(e.to_string()),
            }
        }
    }

    /// Waits for the saves in flight (natively; the browser's store finishes on its own).
    pub fn flush(&mut self) {
        #[cfg(not(target_arch = "wasm32"))]
        {
            let outcomes = self.writer.flush();
            self.apply_outcomes(outcomes);
        }
    }

    /// Saves handed to the writer and not yet written (0 on the web).
    pub fn pending_writes(&self) -> u64 {
        #[cfg(not(target_arch = "wasm32"))]
        return self.writer.pending();
        #[cfg(target_arch = "wasm32")]
        0
    }

    /// True when the session is saved in IndexedDB (web), so local storage need not hold it.
    pub fn uses_indexed_db(&self) -> bool {
        #[cfg(target_arch = "wasm32")]
        return self.idb.is_open();
        #[cfg(not(target_arch = "wasm32"))]
        false
    }

    pub fn session(&self) -> &Session {
        #[cfg(not(target_arch = "wasm32"))]
        return self.file.session();
        #[cfg(target_arch = "wasm32")]
        return &self.session;
    }

    pub fn session_mut(&mut self) -> &mut Session {
        #[cfg(not(target_arch = "wasm32"))]
        return self.file.session_mut();
        #[cfg(target_arch = "wasm32")]
        return &mut self.session;
    }

    /// Where the session is saved, for the UI.
    pub fn location(&self) -> String {
        #[cfg(not(target_arch = "wasm32"))]
        return self.file.path().display().to_string();
        #[cfg(target_arch = "wasm32")]
        return if self.idb.is_open() {
            "browser storage (IndexedDB)".into()
        } else {
            "browser local storage".into()
        };
    }

    /// Saves now: natively the text is prepared here and written atomically by the writer thread
    /// (its outcome arrives in [`Self::poll`]); on the web in IndexedDB, asynchronously.
    pub fn save(&mut self) {
        #[cfg(not(target_arch = "wasm32"))]
        match self.file.prepare_save() {
            Ok(prepared) => {
                if let Some(result) = self.writer.submit(prepared) {
                    self.apply_outcomes(vec![(1, result)]);
                }
            }
            Err(e) => self.last_error = Some(e.to_string()),
        }
        #[cfg(target_arch = "wasm32")]
        {
            self.session.touch();
            self.idb.write(self.session.to_json_string());
            self.saves += 1;
        }
    }

    /// Saves under another path and continues there.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn save_as(&mut self, path: &std::path::Path) {
        // The autosaves of the old path land first.
        self.flush();
        match self.file.save_as(path) {
            Ok(()) => {
                self.saves += 1;
                self.last_error = None;
            }
            Err(e) => self.last_error = Some(e.to_string()),
        }
    }

    /// JSON text for the web storage.
    pub fn to_json_string(&self) -> String {
        self.session().to_json_string()
    }
}

/// A change to record in the session.
#[derive(Clone, Debug)]
pub enum Change {
    /// A new arrow edit (also a redo).
    Arrow(Edit),
    /// An undone edit: the arrow went back to `before` (logged chronologically, like any change).
    Undo(Edit),
    Instruction(String),
    Notes(String),
    Label(Option<lilac_core::visual_prompt::PromptErrorLabel>),
    /// A new MLLM answer from "Ask MLLM" (its arrow edit included).
    Asked(lilac_core::session::AskedPrompt),
}

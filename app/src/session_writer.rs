//! Writing the session file off the UI thread (native).
//!
//! Every edit autosaves, and an atomic save ends in two `fsync`s (the file, then its folder),
//! which on a busy disk take tens of milliseconds: on the UI thread that is a dropped frame after
//! every arrow drag. [`SessionWriter`] hands the session's JSON text, prepared on the UI thread
//! ([`lilac_core::session::SessionFile::prepare_save`]: refusals, backup, text), to one writer
//! thread. Writes happen in order; when several are queued for the same file only the newest is
//! written, as it holds all the earlier edits. Outcomes come back through [`SessionWriter::poll`].
//!
//! Nothing is lost by the hand-off: a write in flight finishes before the writer is dropped
//! ([`Drop`] joins the thread) and [`SessionWriter::flush`] waits for all of them (before "Save
//! as", at exit). A process killed mid-write leaves the previous file whole (the write is atomic),
//! exactly as a synchronous save killed at the same moment would.

use std::sync::mpsc;
use std::thread::JoinHandle;

use lilac_core::session::{PreparedSave, SessionError};

/// The outcome of one write: how many saves it covered (superseded ones included) and its result.
type Outcome = (u64, Result<(), SessionError>);

/// The writer thread and the channels to it.
pub struct SessionWriter {
    jobs: Option<mpsc::Sender<PreparedSave>>,
    outcomes: mpsc::Receiver<Outcome>,
    thread: Option<JoinHandle<()>>,
    /// Saves submitted whose outcome has not been collected.
    in_flight: u64,
}

impl Default for SessionWriter {
    fn default() -> Self {
        Self::new()
    }
}

impl SessionWriter {
    pub fn new() -> Self {
        let (jobs, job_rx) = mpsc::channel::<PreparedSave>();
        let (done, outcomes) = mpsc::channel();
        let thread = std::thread::Builder::new()
            .name("session-writer".into())
            .spawn(move || {
                let mut next = job_rx.recv().ok();
                while let Some(mut job) = next.take() {
                    let mut covered = 1;
                    // Later saves of the same file supersede this one.
                    loop {
                        match job_rx.try_recv() {
                            Ok(newer) if newer.path == job.path => {
                                job = newer;
                                covered += 1;
                            }
                            Ok(other) => {
                                next = Some(other);
                                break;
                            }
                            Err(_) => break,
                        }
                    }
                    if done.send((covered, job.write())).is_err() {
                        return;
                    }
                    if next.is_none() {
                        next = job_rx.recv().ok();
                    }
                }
            })
            .ok();
        Self {
            jobs: thread.as_ref().map(|_| jobs),
            outcomes,
            thread,
            in_flight: 0,
        }
    }

    /// Queues a save; without a writer thread (it could not be started) it is written here.
    pub fn submit(&mut self, save: PreparedSave) -> Option<Result<(), SessionError>> {
        match &self.jobs {
            Some(tx) => match tx.send(save) {
                Ok(()) => {
                    self.in_flight += 1;
                    None
                }
                Err(mpsc::SendError(save)) => Some(save.write()),
            },
            None => Some(save.write()),
        }
    }

    /// Saves whose writes finished since the last call: (saves covered, result) each.
    pub fn poll(&mut self) -> Vec<Outcome> {
        let mut out = Vec::new();
        while let Ok(o) = self.outcomes.try_recv() {
            self.in_flight = self.in_flight.saturating_sub(o.0);
            out.push(o);
        }
        out
    }

    /// Waits until every queued save is written, and returns their outcomes.
    pub fn flush(&mut self) -> Vec<Outcome> {
        let mut out = self.poll();
        while self.in_flight > 0 {
            match self.outcomes.recv() {
                Ok(o) => {
                    self.in_flight = self.in_flight.saturating_sub(o.0);
                    out.push(o);
                }
                Err(_) => break,
            }
        }
        out
    }

    /// Saves queued and not yet reported.
    pub fn pending(&self) -> u64 {
        self.in_flight
    }
}

impl Drop for SessionWriter {
    fn drop(&mut self) {
        // Closing the channel ends the thread after the queued writes.
        self.jobs = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use lilac_core::session::{Session, SessionFile};

    use super::*;

    fn temp(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("lilac-writer-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    #[test]
    fn queued_saves_are_written_in_order_and_the_last_one_wins() {
        let dir = temp("order");
        let path = dir.join("s.json");
        let mut file = SessionFile::open(&path);
        let mut w = SessionWriter::new();
        for i in 0..20 {
            file.session_mut()
                .episode_or_insert("set", &format!("ep{i}"), None, "push")
                .set_notes(&format!("note {i}"));
            assert!(w.submit(file.prepare_save().expect("saveable")).is_none());
        }
        let outcomes = w.flush();
        assert_eq!(outcomes.iter().map(|o| o.0).sum::<u64>(), 20);
        assert!(outcomes.iter().all(|o| o.1.is_ok()), "{outcomes:?}");
        assert_eq!(w.pending(), 0);
        let saved = Session::load(&path).expect("written");
        assert_eq!(saved.episodes.len(), 20);
        assert_eq!(
            saved.episode("set", "ep19").map(|e| e.notes.as_str()),
            Some("note 19")
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn dropping_the_writer_finishes_its_writes() {
        let dir = temp("drop");
        let path = dir.join("s.json");
        let mut file = SessionFile::open(&path);
        file.session_mut()
            .episode_or_insert("set", "ep0", None, "push")
            .set_notes("kept");
        let mut w = SessionWriter::new();
        w.submit(file.prepare_save().expect("saveable"));
        drop(w);
        let saved = Session::load(&path).expect("written before the drop returned");
        assert_eq!(
            saved.episode("set", "ep0").map(|e| e.notes.as_str()),
            Some("kept")
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_failed_write_is_reported() {
        let dir = temp("fail");
        std::fs::create_dir_all(&dir).expect("dir");
        // A folder where the file should be: the rename fails.
        let path = dir.join("s.json");
        std::fs::create_dir_all(path.join("x")).expect("a folder in the way");
        let mut file = SessionFile::open(&dir.join("other.json"));
        let mut save = file.prepare_save().expect("saveable");
        save.path = path;
        let mut w = SessionWriter::new();
        w.submit(save);
        let outcomes = w.flush();
        assert_eq!(outcomes.len(), 1);
        assert!(outcomes[0].1.is_err(), "{outcomes:?}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}

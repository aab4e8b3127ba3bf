//! Session files: the schema 1 → 2 migration with its backup, and crash safety of saving under
//! `kill -9`.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use lilac_core::rng::Rng;
use lilac_core::session::{self, LabelState, Session, SessionFile, SESSION_SCHEMA_VERSION};
use lilac_core::PromptErrorLabel;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lilac-sessions-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

const V1: &str = r#"{
  "schema_version": 1,
  "created": "2025-01-01T00:00:00.000Z",
  "modified": "2025-01-02T00:00:00.000Z",
  "episodes": [
    {"set_path": "set", "episode_id": "synth-000001",
     "mllm_arrow": {"start": [1.0, 2.0], "end": [3.0, 4.0]},
     "edited_arrow": {"start": [1.0, 2.0], "end": [9.0, 9.0]},
     "original_instruction": "push it", "edited_instruction": "push it",
     "history": [{"kind": "move_end", "before": {"start": [1.0, 2.0], "end": [3.0, 4.0]},
                  "after": {"start": [1.0, 2.0], "end": [9.0, 9.0]},
                  "timestamp": "2025-01-01T00:00:01.000Z"}],
     "notes": "too short", "error_label": "overly_short",
     "created": "2025-01-01T00:00:00.000Z", "modified": "2025-01-01T00:00:01.000Z"}
  ]
}
"#;

#[test]
fn v1_opens_unchanged_and_is_backed_up_at_the_first_save() {
    let dir = temp_dir("migrate");
    let path = dir.join("me.json");
    std::fs::write(&path, V1).unwrap();

    let mut f = SessionFile::open(&path);
    assert!(!f.is_read_only(), "{:?}", f.load_error());
    assert!(f.is_old_schema());
    let e = f.session().episode("set", "synth-000001").unwrap();
    assert_eq!(e.error_label, Some(PromptErrorLabel::OverlyShort));
    assert_eq!(e.state, LabelState::Labelled);
    assert_eq!(e.history.len(), 1);
    assert_eq!(e.notes, "too short");
    // Opening does not touch the file and writes no backup.
    assert_eq!(std::fs::read_to_string(&path).unwrap(), V1);
    let backup = session::v1_backup_path(&path);
    assert_eq!(backup, dir.join("me.json.v1.bak"));
    assert!(!backup.exists());

    // The first edit's save writes the backup (the original bytes) and schema 2.
    f.session_mut()
        .episode_mut("set", "synth-000001")
        .unwrap()
        .label_as(PromptErrorLabel::IncorrectEndPoint, "ana", false);
    f.save().unwrap();
    assert!(!f.is_old_schema());
    assert_eq!(std::fs::read_to_string(&backup).unwrap(), V1);
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains(&format!("\"schema_version\": {SESSION_SCHEMA_VERSION}")));
    let (back, version) = Session::load_versioned(&path).unwrap();
    assert_eq!(version, SESSION_SCHEMA_VERSION);
    let e = back.episode("set", "synth-000001").unwrap();
    assert_eq!(e.error_label, Some(PromptErrorLabel::IncorrectEndPoint));
    assert_eq!(e.annotator, "ana");
    assert_eq!(e.history.len(), 1, "the v1 history is kept");

    // A second save leaves the backup as it was.
    std::fs::write(&backup, "kept").unwrap();
    f.save().unwrap();
    assert_eq!(std::fs::read_to_string(&backup).unwrap(), "kept");
}

const CHILD_ENV: &str = "LILAC_SESSION_CRASH_CHILD";

/// Helper run as a child process by [`sessions_survive_kill_9`]: appends one entry per save and prints
/// `saved <id>` after each save returned. Does nothing unless the environment names a file.
#[test]
#[ignore = "child process of sessions_survive_kill_9"]
fn crash_child_writes_edits() {
    let Some(path) = std::env::var_os(CHILD_ENV) else {
        return;
    };
    let path = PathBuf::from(path);
    let start: usize = std::env::var("LILAC_SESSION_CRASH_START")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    let mut f = SessionFile::open(&path);
    assert!(!f.is_read_only(), "{:?}", f.load_error());
    for i in start.. {
        let id = format!("ep{i}");
        let e = f.session_mut().episode_or_insert("set", &id, None, "x");
        e.set_notes(&format!("note {i}"));
        e.label_as(PromptErrorLabel::ALL[i % 7], "child", i % 2 == 0);
        f.save().unwrap();
        println!("saved {i}");
    }
}

fn run_child_until_killed(exe: &Path, path: &Path, start: usize, rng: &mut Rng) -> Vec<usize> {
    let mut child = Command::new(exe)
        .args([
            "--ignored",
            "--exact",
            "crash_child_writes_edits",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD_ENV, path)
        .env("LILAC_SESSION_CRASH_START", start.to_string())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let mut lines = BufReader::new(stdout).lines();
    let wait_for = rng.below(4);
    let mut acked = Vec::new();
    while acked.len() < wait_for {
        match lines.next() {
            Some(Ok(line)) => {
                if let Some(i) = line.strip_prefix("saved ") {
                    acked.push(i.parse().unwrap());
                }
            }
            _ => break,
        }
    }
    // Kill at a random moment: right away, or after spinning a random while.
    let spin_us = rng.below(3000) as u64;
    std::thread::sleep(std::time::Duration::from_micros(spin_us));
    child.kill().unwrap(); // SIGKILL on Unix
    child.wait().unwrap();
    // Lines the child printed before it died were acknowledged too.
    for line in lines.map_while(Result::ok) {
        if let Some(i) = line.strip_prefix("saved ") {
            acked.push(i.parse().unwrap());
        }
    }
    acked
}

#[cfg(unix)]
#[test]
fn sessions_survive_kill_9() {
    let dir = temp_dir("kill9");
    let path = dir.join("crash.json");
    let exe = std::env::current_exe().unwrap();
    let mut rng = Rng::new(13);
    let mut acked_total: Vec<usize> = Vec::new();
    let mut next = 0;
    let runs = 200;
    for run in 0..runs {
        let acked = run_child_until_killed(&exe, &path, next, &mut rng);
        acked_total.extend(&acked);
        if let Some(max) = acked_total.iter().max() {
            next = next.max(max + 1);
        }
        if !path.exists() {
            assert!(
                acked_total.is_empty(),
                "run {run}: acknowledged saves but no file"
            );
            continue;
        }
        let s = Session::load(&path)
            .unwrap_or_else(|e| panic!("run {run}: the file is not a valid session: {e}"));
        for i in &acked_total {
            let e = s
                .episode("set", &format!("ep{i}"))
                .unwrap_or_else(|| panic!("run {run}: acknowledged edit ep{i} lost"));
            assert_eq!(e.notes, format!("note {i}"));
            assert_eq!(e.error_label, Some(PromptErrorLabel::ALL[i % 7]));
        }
        // Entries past the last acknowledged one may exist (saved, killed before printing); the next
        // child starts after them.
        next = next.max(s.episodes.len());
    }
    assert!(
        acked_total.len() >= 100,
        "only {} saves were acknowledged over {runs} runs",
        acked_total.len()
    );
    eprintln!(
        "{runs} kill -9 runs, {} acknowledged saves, all present",
        acked_total.len()
    );
}

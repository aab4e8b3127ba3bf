//! Opening a big set (`lilac-studio --bench-open SET [--visits N]`): the time from "open" to the first
//! episode on screen, then N episodes visited evenly across the set (each loads its image and depth
//! and unprojects the cloud, as selecting it in the list does), and the process's peak resident
//! memory. The catalog lists episodes from `dataset.json` alone and the app holds only the episode
//! on screen, so memory stays bounded however large the set is.

use std::fmt;
use std::path::Path;

use web_time::Instant;

use crate::app::PersistedState;
use crate::sessions::SessionStore;
use crate::StudioApp;

/// What the benchmark measured.
#[derive(Clone, Debug, PartialEq)]
pub struct OpenBenchReport {
    pub episodes: usize,
    /// From opening the set to the first episode loaded (catalog + episode + cloud).
    pub first_episode_ms: f64,
    pub visits: usize,
    pub visit_p50_ms: f64,
    pub visit_max_ms: f64,
    /// Resident memory after the first episode and after the visits, MiB (Linux only).
    pub rss_after_open_mib: Option<f64>,
    pub rss_after_visits_mib: Option<f64>,
    /// The process's peak resident memory, MiB (Linux only).
    pub peak_rss_mib: Option<f64>,
}

impl fmt::Display for OpenBenchReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mib = |v: Option<f64>| v.map_or("n/a".to_string(), |m| format!("{m:.0} MiB"));
        writeln!(
            f,
            "opened {} episodes: first episode shown after {:.0} ms",
            self.episodes, self.first_episode_ms
        )?;
        writeln!(
            f,
            "{} episodes visited across the set: p50 {:.1} ms, max {:.1} ms each",
            self.visits, self.visit_p50_ms, self.visit_max_ms
        )?;
        write!(
            f,
            "resident memory: {} after the first episode, {} after the visits, peak {}",
            mib(self.rss_after_open_mib),
            mib(self.rss_after_visits_mib),
            mib(self.peak_rss_mib)
        )
    }
}

/// A `/proc/self/status` field in MiB (`VmRSS`, `VmHWM`).
fn proc_status_mib(field: &str) -> Option<f64> {
    let text = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = text.lines().find(|l| l.starts_with(field))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// Opens `set` as the app does (no window, no flow model) and visits `visits` episodes.
pub fn run_open_bench(set: &Path, visits: usize) -> anyhow::Result<OpenBenchReport> {
    let session =
        std::env::temp_dir().join(format!("lilac-bench-open-{}.json", std::process::id()));
    let mut app = StudioApp::with_state(PersistedState::default(), SessionStore::open(&session));
    let t0 = Instant::now();
    app.open_path(set.to_path_buf());
    let first_episode_ms = t0.elapsed().as_secs_f64() * 1e3;
    if let Some(e) = app.errors.first() {
        anyhow::bail!("{e}");
    }
    let episodes = app.catalog.as_ref().map_or(0, |c| c.entries.len());
    if app.current.is_none() {
        anyhow::bail!("no episode of {} could be shown", set.display());
    }
    let rss_after_open_mib = proc_status_mib("VmRSS:");
    let n = visits.min(episodes);
    let mut ms = Vec::with_capacity(n);
    for k in 0..n {
        let i = k * episodes / n.max(1);
        let t = Instant::now();
        app.select(i);
        ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    if let Some(e) = app.errors.first() {
        anyhow::bail!("{e}");
    }
    ms.sort_by(f64::total_cmp);
    let _ = std::fs::remove_file(&session);
    Ok(OpenBenchReport {
        episodes,
        first_episode_ms,
        visits: n,
        visit_p50_ms: ms.get(n / 2).copied().unwrap_or(0.0),
        visit_max_ms: ms.last().copied().unwrap_or(0.0),
        rss_after_open_mib,
        rss_after_visits_mib: proc_status_mib("VmRSS:"),
        peak_rss_mib: proc_status_mib("VmHWM:"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_open_bench_opens_a_set_and_visits_its_episodes() {
        let root =
            std::env::temp_dir().join(format!("lilac-bench-open-set-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let cfg = lilac_core::synth::SynthConfig {
            size_px: 64,
            points: 8,
            ..Default::default()
        };
        lilac_core::synth::generate::write_set(&root, 6, 3, &cfg, 0.2, 0.2, |_, _| {})
            .expect("the set is written");
        let r = run_open_bench(&root, 4).expect("the set opens");
        assert_eq!((r.episodes, r.visits), (6, 4));
        assert!(r.first_episode_ms > 0.0 && r.visit_max_ms >= r.visit_p50_ms);
        assert!(run_open_bench(&root.join("missing"), 4).is_err());
        let _ = std::fs::remove_dir_all(&root);
    }
}

//! The label statistics window (View → Label statistics): the paper's table from core's
//! [`lilac_core::labels::summary`] over the open set's session entries — count and share of the labelled
//! episodes per category in the paper's order, progress (labelled / total, reviewed, disputed, unsure) —
//! the same per task tag, and a bar chart of the counts (egui_plot; x is the category's default key).

use lilac_core::labels::summary::{summarize, EpisodeInfo, GroupSummary, Summary};
use lilac_core::labels::{set_name, EntryKey};
use lilac_core::session::Session;

use crate::StudioApp;

/// The summary of the open set: its session entries, with totals and task tags from the queue items.
pub fn open_set_summary(app: &StudioApp) -> Option<Summary> {
    let catalog = app.catalog.as_ref()?;
    let key = catalog.key();
    let mut session = Session::new();
    session.episodes = app
        .sessions
        .session()
        .episodes
        .iter()
        .filter(|e| e.set_path == key)
        .cloned()
        .collect();
    let set = set_name(&key);
    let infos: Vec<EpisodeInfo> = if app.labelling.items.len() == catalog.entries.len() {
        app.labelling
            .items
            .iter()
            .map(|i| EpisodeInfo {
                key: EntryKey {
                    set_name: set.clone(),
                    episode_id: i.episode_id.clone(),
                },
                task: i.task.clone(),
                truth: None,
            })
            .collect()
    } else {
        catalog
            .entries
            .iter()
            .map(|e| EpisodeInfo {
                key: EntryKey {
                    set_name: set.clone(),
                    episode_id: e.id.clone(),
                },
                task: None,
                truth: None,
            })
            .collect()
    };
    Some(summarize(&[session], Some(&infos), None))
}

/// The statistics window, when open.
pub fn stats_window_ui(app: &mut StudioApp, ctx: &egui::Context) {
    if !app.labelling.show_stats {
        return;
    }
    let mut open = true;
    let summary = open_set_summary(app);
    egui::Window::new("Label statistics")
        .open(&mut open)
        .default_width(420.0)
        .show(ctx, |ui| match &summary {
            None => {
                ui.label("no set open");
            }
            Some(s) => stats_ui(ui, s),
        });
    app.labelling.show_stats = open;
}

/// The table, the progress line, the per-task tables and the chart.
pub fn stats_ui(ui: &mut egui::Ui, s: &Summary) {
    let o = &s.overall;
    ui.label(format!(
        "labelled {} / {} ({:.1} %), reviewed {}, disputed {}, unsure {}",
        o.labelled,
        o.total,
        percent(o.labelled, o.total),
        s.reviewed,
        s.disputed,
        s.unsure
    ));
    group_table(ui, "overall", o);
    bar_chart(ui, o);
    if !s.per_task.is_empty() {
        egui::CollapsingHeader::new("per task")
            .default_open(false)
            .show(ui, |ui| {
                for (task, g) in &s.per_task {
                    ui.label(format!("{task}: labelled {} / {}", g.labelled, g.total));
                    group_table(ui, task, g);
                }
            });
    }
}

fn percent(part: u64, whole: u64) -> f64 {
    if whole == 0 {
        0.0
    } else {
        100.0 * part as f64 / whole as f64
    }
}

fn group_table(ui: &mut egui::Ui, id: &str, g: &GroupSummary) {
    egui::Grid::new(("stats", id))
        .striped(true)
        .num_columns(3)
        .show(ui, |ui| {
            ui.strong("category");
            ui.strong("count");
            ui.strong("% of labelled");
            ui.end_row();
            for r in &g.rows {
                ui.label(r.name);
                ui.label(r.count.to_string());
                ui.label(format!("{:.1}", r.percent));
                ui.end_row();
            }
            ui.strong("failures");
            ui.strong(g.failures().to_string());
            ui.strong(format!("{:.1}", percent(g.failures(), g.labelled)));
            ui.end_row();
        });
}

/// Counts per category as an egui_plot bar chart, x = the category's key (1-6, 0 = correct).
fn bar_chart(ui: &mut egui::Ui, g: &GroupSummary) {
    let bars: Vec<egui_plot::Bar> = g
        .rows
        .iter()
        .enumerate()
        .map(|(i, r)| {
            egui_plot::Bar::new(i as f64 + 1.0, r.count as f64)
                .name(r.name)
                .width(0.7)
        })
        .collect();
    let chart = egui_plot::BarChart::new("labels", bars).color(crate::theme::GROUND_TRUTH);
    egui_plot::Plot::new("label-counts")
        .height(120.0)
        .allow_drag(false)
        .allow_zoom(false)
        .allow_scroll(false)
        .show_x(false)
        .x_axis_formatter(|mark, _range| match mark.value.round() as i64 {
            7 => "0".into(),
            v @ 1..=6 => v.to_string(),
            _ => String::new(),
        })
        .show(ui, |plot| plot.bar_chart(chart));
}

#[cfg(test)]
mod tests {
    use egui_kittest::kittest::Queryable;
    use egui_kittest::Harness;
    use lilac_core::visual_prompt::PromptErrorLabel;

    use crate::app::PersistedState;
    use crate::sessions::SessionStore;
    use crate::StudioApp;

    #[test]
    fn the_table_counts_this_sets_labels_in_the_papers_order() {
        let path = std::env::temp_dir().join(format!("lilac-stats-{}.json", std::process::id()));
        let _ = std::fs::remove_file(&path);
        let mut state = PersistedState::default();
        state.labelling.annotator = "ann".into();
        let mut app = StudioApp::with_state(state, SessionStore::open(&path));
        app.open_bundled();
        // An entry of another set must not count.
        app.sessions
            .session_mut()
            .episode_or_insert("/data/other-set", "x", None, "")
            .label_as(PromptErrorLabel::Invalid, "ann", false);
        app.set_labelling(true);
        app.label_current(PromptErrorLabel::OverlyShort);
        app.label_current(PromptErrorLabel::OverlyShort);
        app.label_current(PromptErrorLabel::Ok);
        let total = app.catalog.as_ref().expect("open").entries.len() as u64;
        let s = super::open_set_summary(&app).expect("a set is open");
        assert_eq!((s.overall.labelled, s.overall.total), (3, total));
        let counts: Vec<u64> = s.overall.rows.iter().map(|r| r.count).collect();
        assert_eq!(counts, vec![0, 2, 0, 0, 0, 0, 1]);
        assert_eq!(s.overall.rows[1].label, PromptErrorLabel::OverlyShort);
        assert!(
            !s.per_task.is_empty(),
            "the bundled episodes have task tags"
        );

        app.labelling.show_stats = true;
        let mut h = Harness::builder()
            .with_size(egui::vec2(600.0, 700.0))
            .build_ui_state(
                |ui, app: &mut StudioApp| super::stats_window_ui(app, ui.ctx()),
                app,
            );
        h.run();
        h.get_by_label_contains(&format!("labelled 3 / {total}"));
        assert_eq!(
            h.query_all_by_label("66.7").count(),
            2,
            "overly short and failures"
        );
        h.get_by_label("33.3");
        let _ = std::fs::remove_file(&path);
    }
}

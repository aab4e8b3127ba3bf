//! The label statistics window (View → Label statistics): the paper's table from core's
//! [`lilac_core::labels::summary`] over the open set's session entries — count and share of the labelled
//! episodes per category in the paper's order, progress (labelled / total, reviewed, disputed, unsure) —
//! the same per task tag, and a bar chart of the counts.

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

/// Counts per category as bars (painted directly; one bar per row of the table).
fn bar_chart(ui: &mut egui::Ui, g: &GroupSummary) {
    let max = g.rows.iter().map(|r| r.count).max().unwrap_or(0).max(1) as f32;
    let (rect, _) = ui.allocate_exact_size(
        egui::vec2(ui.available_width().min(400.0), 90.0),
        egui::Sense::hover(),
    );
    let painter = ui.painter_at(rect);
    let n = g.rows.len().max(1) as f32;
    let slot = rect.width() / n;
    for (i, r) in g.rows.iter().enumerate() {
        let h = (rect.height() - 14.0) * r.count as f32 / max;
        let x0 = rect.left() + slot * i as f32 + 2.0;
        let bar = egui::Rect::from_min_max(
            egui::pos2(x0, rect.bottom() - 14.0 - h),
            egui::pos2(x0 + slot - 4.0, rect.bottom() - 14.0),
        );
        painter.rect_filled(bar, 2.0, crate::theme::GROUND_TRUTH);
        painter.text(
            egui::pos2(bar.center().x, rect.bottom()),
            egui::Align2::CENTER_BOTTOM,
            if r.label == lilac_core::visual_prompt::PromptErrorLabel::Ok {
                "0".to_string()
            } else {
                (i + 1).to_string()
            },
            egui::FontId::proportional(10.0),
            ui.visuals().text_color(),
        );
    }
}

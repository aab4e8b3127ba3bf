//! The paper's error table from labelled sessions: count and share of each category (in
//! [`PAPER_ORDER`]), progress, a breakdown per task tag and, where the set records the true error
//! category of each arrow (`visual_prompt_error`, which the synthetic benchmark writes from the label the
//! simulated MLLM injected), the confusion matrix of human against true labels — a check of the
//! labellers. Honeypots are a fixed, seeded sample of such episodes whose accuracy is reported apart.
//!
//! Several sessions are read as one: per episode ([`EntryKey`]) the first labelled entry counts.

use std::collections::{BTreeMap, HashMap};

use serde::Serialize;

use super::agreement::{agreement_of_pairs, Agreement};
use super::{display_name, paper_index, set_name, EntryKey, PAPER_ORDER};
use crate::format::{Dataset, EpisodeError};
use crate::rng::Rng;
use crate::session::{LabelState, Session};
use crate::visual_prompt::PromptErrorLabel;

/// What the summary needs to know of a set's episode (read from `episode.json`, no images).
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeInfo {
    pub key: EntryKey,
    /// `tags.task`, if any.
    pub task: Option<String>,
    /// The recorded true category (`visual_prompt_error`).
    pub truth: Option<PromptErrorLabel>,
}

/// Reads every episode's tags and recorded category (all splits).
pub fn episode_infos(dataset: &Dataset) -> Result<Vec<EpisodeInfo>, EpisodeError> {
    let set = set_name(&dataset.root.to_string_lossy());
    dataset
        .all_ids()
        .into_iter()
        .map(|id| {
            let ep = dataset.read_episode(&id)?;
            Ok(EpisodeInfo {
                key: EntryKey {
                    set_name: set.clone(),
                    episode_id: id,
                },
                task: ep.tags.as_ref().and_then(|t| t.get("task").cloned()),
                truth: ep.prompt_error(),
            })
        })
        .collect()
}

/// Seeded choice of `count` honeypot episodes among those with a recorded category (sorted ids).
pub fn pick_honeypots(infos: &[EpisodeInfo], count: usize, seed: u64) -> Vec<EntryKey> {
    let mut keys: Vec<EntryKey> = infos
        .iter()
        .filter(|i| i.truth.is_some())
        .map(|i| i.key.clone())
        .collect();
    keys.sort();
    Rng::new(seed).shuffle(&mut keys);
    keys.truncate(count);
    keys.sort();
    keys
}

/// One row of the table.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CategoryRow {
    pub label: PromptErrorLabel,
    pub name: &'static str,
    pub count: u64,
    /// Share of the labelled episodes, percent (0 when none is labelled).
    pub percent: f64,
}

/// Counts of one group of episodes.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GroupSummary {
    /// Episodes in the group (of the set when given, else of the sessions).
    pub total: u64,
    /// Episodes with a label.
    pub labelled: u64,
    pub rows: Vec<CategoryRow>,
}

impl GroupSummary {
    fn from_counts(total: u64, counts: &[u64; 7]) -> Self {
        let labelled: u64 = counts.iter().sum();
        let rows = PAPER_ORDER
            .iter()
            .enumerate()
            .map(|(i, l)| CategoryRow {
                label: *l,
                name: display_name(*l),
                count: counts[i],
                percent: if labelled == 0 {
                    0.0
                } else {
                    100.0 * counts[i] as f64 / labelled as f64
                },
            })
            .collect();
        Self {
            total,
            labelled,
            rows,
        }
    }

    /// Failures (every category but correct).
    pub fn failures(&self) -> u64 {
        self.rows
            .iter()
            .filter(|r| r.label != PromptErrorLabel::Ok)
            .map(|r| r.count)
            .sum()
    }
}

/// The summary of labelled sessions.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Summary {
    pub overall: GroupSummary,
    pub reviewed: u64,
    pub disputed: u64,
    pub unsure: u64,
    /// Per `tags.task` (only with a set).
    pub per_task: BTreeMap<String, GroupSummary>,
    /// Human (A) against recorded (B) labels over every labelled episode with a recorded category.
    pub vs_truth: Option<Agreement>,
    /// The same over the honeypot episodes only.
    pub honeypots: Option<Agreement>,
}

/// Summarises `sessions`; with `infos` the totals and tags are the set's, and labels are checked against
/// recorded categories; `honeypots` restricts a second check to those episodes.
pub fn summarize(
    sessions: &[Session],
    infos: Option<&[EpisodeInfo]>,
    honeypots: Option<&[EntryKey]>,
) -> Summary {
    let mut labels: HashMap<EntryKey, PromptErrorLabel> = HashMap::new();
    let mut states: HashMap<EntryKey, (LabelState, bool)> = HashMap::new();
    for s in sessions {
        for e in &s.episodes {
            let key = EntryKey::of(e);
            if let Some(l) = e.error_label {
                labels.entry(key.clone()).or_insert(l);
            }
            states.entry(key).or_insert((e.state, e.unsure));
        }
    }
    let count_states =
        |want: LabelState| states.values().filter(|(s, _)| *s == want).count() as u64;
    let reviewed = count_states(LabelState::Reviewed);
    let disputed = count_states(LabelState::Disputed);
    let unsure = states.values().filter(|(_, u)| *u).count() as u64;
    let mut counts = [0u64; 7];
    for l in labels.values() {
        counts[paper_index(*l)] += 1;
    }
    let Some(infos) = infos else {
        return Summary {
            overall: GroupSummary::from_counts(states.len() as u64, &counts),
            reviewed,
            disputed,
            unsure,
            per_task: BTreeMap::new(),
            vs_truth: None,
            honeypots: None,
        };
    };
    let mut per_task_counts: BTreeMap<String, (u64, [u64; 7])> = BTreeMap::new();
    let mut pairs = Vec::new();
    for info in infos {
        let human = labels.get(&info.key).copied();
        if let Some(task) = &info.task {
            let slot = per_task_counts.entry(task.clone()).or_default();
            slot.0 += 1;
            if let Some(h) = human {
                slot.1[paper_index(h)] += 1;
            }
        }
        if let (Some(h), Some(t)) = (human, info.truth) {
            pairs.push((info.key.clone(), h, t));
        }
    }
    let vs_truth = (!pairs.is_empty()).then(|| agreement_of_pairs(&pairs, 0, 0));
    let honeypots = honeypots.map(|keys| {
        let keys: std::collections::HashSet<&EntryKey> = keys.iter().collect();
        let sub: Vec<_> = pairs
            .iter()
            .filter(|(k, _, _)| keys.contains(k))
            .cloned()
            .collect();
        agreement_of_pairs(&sub, 0, 0)
    });
    Summary {
        overall: GroupSummary::from_counts(infos.len() as u64, &counts),
        reviewed,
        disputed,
        unsure,
        per_task: per_task_counts
            .into_iter()
            .map(|(k, (total, c))| (k, GroupSummary::from_counts(total, &c)))
            .collect(),
        vs_truth,
        honeypots,
    }
}

fn pct(part: u64, whole: u64) -> f64 {
    if whole == 0 {
        0.0
    } else {
        100.0 * part as f64 / whole as f64
    }
}

/// The summary as Markdown tables (the paper's layout, then progress, per task, and the truth check).
pub fn to_markdown(s: &Summary) -> String {
    let mut out = String::new();
    out.push_str("| category | count | % of labelled |\n|---|---:|---:|\n");
    for r in &s.overall.rows {
        out.push_str(&format!(
            "| {} | {} | {:.1} |\n",
            r.name, r.count, r.percent
        ));
    }
    out.push_str(&format!(
        "| **failures** | **{}** | **{:.1}** |\n\n",
        s.overall.failures(),
        pct(s.overall.failures(), s.overall.labelled)
    ));
    out.push_str(&format!(
        "progress: {} / {} labelled ({:.1} %), {} reviewed, {} disputed, {} unsure\n",
        s.overall.labelled,
        s.overall.total,
        pct(s.overall.labelled, s.overall.total),
        s.reviewed,
        s.disputed,
        s.unsure
    ));
    if !s.per_task.is_empty() {
        out.push_str("\n| task | labelled / total |");
        for l in PAPER_ORDER {
            out.push_str(&format!(" {} |", display_name(l)));
        }
        out.push_str("\n|---|---:|");
        out.push_str(&"---:|".repeat(PAPER_ORDER.len()));
        out.push('\n');
        for (task, g) in &s.per_task {
            out.push_str(&format!("| {task} | {} / {} |", g.labelled, g.total));
            for r in &g.rows {
                out.push_str(&format!(" {} |", r.count));
            }
            out.push('\n');
        }
    }
    for (title, check) in [
        ("human (rows) vs recorded (columns)", &s.vs_truth),
        (
            "honeypots: human (rows) vs recorded (columns)",
            &s.honeypots,
        ),
    ] {
        let Some(a) = check else { continue };
        out.push_str(&format!(
            "\n{title}: {} episodes, accuracy {:.1} %, κ {}\n\n| |",
            a.items,
            if a.items == 0 {
                0.0
            } else {
                100.0 * a.observed
            },
            a.kappa.map_or("-".to_string(), |k| format!("{k:.3}"))
        ));
        for l in PAPER_ORDER {
            out.push_str(&format!(" {} |", display_name(l)));
        }
        out.push_str("\n|---|");
        out.push_str(&"---:|".repeat(PAPER_ORDER.len()));
        out.push('\n');
        for (i, row) in a.confusion.iter().enumerate() {
            out.push_str(&format!("| {} |", display_name(PAPER_ORDER[i])));
            for c in row {
                out.push_str(&format!(" {c} |"));
            }
            out.push('\n');
        }
    }
    out
}

/// The table as CSV: `group,category,count,percent,labelled,total` rows, group `all` then each task.
pub fn to_csv(s: &Summary) -> String {
    let mut out = String::from("group,category,count,percent,labelled,total\n");
    let groups =
        std::iter::once(("all", &s.overall)).chain(s.per_task.iter().map(|(k, g)| (k.as_str(), g)));
    for (name, g) in groups {
        for r in &g.rows {
            out.push_str(&format!(
                "{name},{},{},{:.2},{},{}\n",
                r.label.as_str(),
                r.count,
                r.percent,
                g.labelled,
                g.total
            ));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::session::EpisodeSession;
    use PromptErrorLabel as L;

    fn info(id: &str, task: &str, truth: L) -> EpisodeInfo {
        EpisodeInfo {
            key: EntryKey {
                set_name: "set".into(),
                episode_id: id.into(),
            },
            task: Some(task.into()),
            truth: Some(truth),
        }
    }

    #[test]
    fn counts_percentages_tasks_and_truth() {
        let mut s = Session::new();
        for (id, l) in [
            ("a", L::Ok),
            ("b", L::Ok),
            ("c", L::OverlyShort),
            ("d", L::IncorrectEndPoint),
        ] {
            let mut e = EpisodeSession::new("/data/set", id, None, "x");
            e.label_as(l, "ann", id == "c");
            s.episodes.push(e);
        }
        s.episodes
            .push(EpisodeSession::new("/data/set", "e", None, "x"));
        let infos = vec![
            info("a", "pick", L::Ok),
            info("b", "pick", L::ReversedDirection),
            info("c", "push_left", L::OverlyShort),
            info("d", "push_left", L::IncorrectEndPoint),
            info("e", "pick", L::Ok),
            info("f", "pick", L::Ok),
        ];
        let sum = summarize(std::slice::from_ref(&s), Some(&infos), None);
        assert_eq!((sum.overall.total, sum.overall.labelled), (6, 4));
        let row = |l: L| sum.overall.rows[paper_index(l)].clone();
        assert_eq!((row(L::Ok).count, row(L::Ok).percent), (2, 50.0));
        assert_eq!(
            (row(L::OverlyShort).count, row(L::OverlyShort).percent),
            (1, 25.0)
        );
        assert_eq!(row(L::Invalid).count, 0);
        assert_eq!(sum.overall.failures(), 2);
        assert_eq!(sum.unsure, 1);
        assert_eq!(sum.overall.rows[0].label, L::IncorrectEndPoint);
        let pick = &sum.per_task["pick"];
        assert_eq!((pick.total, pick.labelled), (4, 2));
        let truth = sum.vs_truth.as_ref().unwrap();
        assert_eq!(truth.items, 4);
        assert!((truth.observed - 0.75).abs() < 1e-12);
        // Human "correct", recorded "reversed direction".
        assert_eq!(
            truth.confusion[paper_index(L::Ok)][paper_index(L::ReversedDirection)],
            1
        );
        let md = to_markdown(&sum);
        assert!(md.contains("| correct | 2 | 50.0 |"), "{md}");
        assert!(md.contains("progress: 4 / 6 labelled (66.7 %)"), "{md}");
        assert!(to_csv(&sum).contains("pick,ok,2,100.00,2,4"));

        let hp = pick_honeypots(&infos, 2, 5);
        assert_eq!(hp.len(), 2);
        assert_eq!(hp, pick_honeypots(&infos, 2, 5));
        let sum = summarize(&[s], Some(&infos), Some(&hp));
        assert!(sum.honeypots.unwrap().items <= 2);
    }
}

//! Merging N annotators' session files into one, losing nothing.
//!
//! Entries are matched by [`EntryKey`]. The first file holding an episode gives the merged entry's
//! edits. Every file's label of the episode goes into `competing_labels` (tagged with its file) when
//! more than one file labelled it; if the labels differ the entry becomes
//! [`LabelState::Disputed`] with no current label, for a reviewer to decide. Any other file's entry
//! whose arrow edits, instruction, notes or review differ from the first one's is kept whole in
//! `merged_variants`. Entries that differ only in their `created`/`modified` stamps are the same work.

use std::collections::HashMap;

use serde::Serialize;

use super::EntryKey;
use crate::session::{EpisodeSession, LabelRecord, LabelState, MergedVariant, Session};

/// What a merge did.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct MergeReport {
    pub files: usize,
    /// Entries in the merged session.
    pub entries: usize,
    /// Labelled in more than one file, all alike.
    pub agreed: usize,
    /// Labelled differently: now disputed.
    pub disputed: usize,
    /// Entries of later files kept whole because their edits differ.
    pub variants: usize,
}

/// Whether two entries hold the same work apart from labels and time stamps.
fn same_work(a: &EpisodeSession, b: &EpisodeSession) -> bool {
    a.mllm_arrow == b.mllm_arrow
        && a.edited_arrow == b.edited_arrow
        && a.edited_bbox == b.edited_bbox
        && a.original_instruction == b.original_instruction
        && a.edited_instruction == b.edited_instruction
        && a.history == b.history
        && a.notes == b.notes
        && a.review == b.review
        && a.merged_variants == b.merged_variants
}

/// An entry's label records: its own (tagged with `source`) and any it already carried from a merge.
fn records_of(e: &EpisodeSession, source: &str) -> Vec<LabelRecord> {
    if !e.competing_labels.is_empty() {
        return e.competing_labels.clone();
    }
    e.label_record()
        .map(|mut r| {
            r.source = source.to_string();
            r
        })
        .into_iter()
        .collect()
}

/// Merges `(name, session)` pairs (the name is written into `source` fields) into one session.
pub fn merge(files: &[(String, Session)]) -> (Session, MergeReport) {
    let mut out = Session::new();
    let mut index: HashMap<EntryKey, usize> = HashMap::new();
    let mut records: Vec<Vec<LabelRecord>> = Vec::new();
    let mut report = MergeReport {
        files: files.len(),
        ..Default::default()
    };
    for (name, session) in files {
        for e in &session.episodes {
            let key = EntryKey::of(e);
            match index.get(&key) {
                None => {
                    index.insert(key, out.episodes.len());
                    records.push(records_of(e, name));
                    out.episodes.push(e.clone());
                }
                Some(&i) => {
                    records[i].extend(records_of(e, name));
                    let base = &mut out.episodes[i];
                    if !same_work(base, e) {
                        base.merged_variants.push(MergedVariant {
                            source: name.clone(),
                            entry: Box::new(e.clone()),
                        });
                        report.variants += 1;
                    }
                }
            }
        }
    }
    for (e, recs) in out.episodes.iter_mut().zip(records) {
        if recs.len() < 2 {
            // One label in all files: the merged entry carries it (it may come from a later file).
            if let (Some(r), None) = (recs.first(), e.error_label) {
                e.error_label = Some(r.label);
                e.annotator = r.annotator.clone();
                e.labelled_at = r.labelled_at.clone();
                e.unsure = r.unsure;
                if e.state == LabelState::Todo {
                    e.state = LabelState::Labelled;
                }
            }
            continue;
        }
        let first = recs[0].label;
        if recs.iter().all(|r| r.label == first) {
            report.agreed += 1;
            if e.state == LabelState::Disputed {
                e.state = LabelState::Labelled;
            }
            e.error_label = Some(first);
        } else {
            report.disputed += 1;
            e.state = LabelState::Disputed;
            e.error_label = None;
            e.unsure = false;
        }
        e.competing_labels = recs;
    }
    report.entries = out.episodes.len();
    (out, report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::session::EditKind;
    use crate::visual_prompt::{Arrow, PromptErrorLabel as L};

    fn entry(id: &str, label: Option<L>, who: &str) -> EpisodeSession {
        let mut e =
            EpisodeSession::new("/a/set", id, Some(Arrow::new([0.0, 0.0], [5.0, 5.0])), "x");
        if let Some(l) = label {
            e.label_as(l, who, false);
        }
        e
    }

    #[test]
    fn agreeing_disputed_and_single_entries() {
        let mut a = Session::new();
        a.episodes.push(entry("e1", Some(L::Ok), "ann"));
        a.episodes.push(entry("e2", Some(L::OverlyShort), "ann"));
        a.episodes.push(entry("e3", None, "ann"));
        let mut b = Session::new();
        let mut e1 = entry("e1", Some(L::Ok), "bob");
        e1.set_path = "/elsewhere/set".into(); // same set, other folder
        b.episodes.push(e1);
        b.episodes.push(entry("e2", Some(L::Invalid), "bob"));
        let mut e4 = entry("e4", Some(L::Invalid), "bob");
        e4.edit_arrow(EditKind::Delete, None);
        b.episodes.push(e4);
        let (m, r) = merge(&[("a.json".into(), a), ("b.json".into(), b)]);
        assert_eq!(
            r,
            MergeReport {
                files: 2,
                entries: 4,
                agreed: 1,
                disputed: 1,
                variants: 0
            }
        );
        let e2 = m.episode("/a/set", "e2").unwrap();
        assert_eq!(e2.state, LabelState::Disputed);
        assert_eq!(e2.error_label, None);
        let got: Vec<_> = e2
            .competing_labels
            .iter()
            .map(|r| (r.label, r.annotator.as_str(), r.source.as_str()))
            .collect();
        assert_eq!(
            got,
            vec![
                (L::OverlyShort, "ann", "a.json"),
                (L::Invalid, "bob", "b.json")
            ]
        );
        let e1 = m.episode("/a/set", "e1").unwrap();
        assert_eq!(
            (e1.state, e1.error_label),
            (LabelState::Labelled, Some(L::Ok))
        );
        assert_eq!(e1.competing_labels.len(), 2);
        assert_eq!(m.episode("/a/set", "e4").unwrap().edited_arrow, None);
        // e3: unlabelled in a, absent in b.
        assert_eq!(m.episode("/a/set", "e3").unwrap().state, LabelState::Todo);
    }

    #[test]
    fn a_label_from_a_later_file_is_adopted() {
        let mut a = Session::new();
        a.episodes.push(entry("e1", None, "ann"));
        let mut b = Session::new();
        b.episodes.push(entry("e1", Some(L::Invalid), "bob"));
        let (m, _) = merge(&[("a".into(), a), ("b".into(), b)]);
        let e = &m.episodes[0];
        assert_eq!(
            (e.error_label, e.annotator.as_str()),
            (Some(L::Invalid), "bob")
        );
        assert_eq!(e.state, LabelState::Labelled);
    }

    #[test]
    fn differing_edits_are_kept_as_variants() {
        let mut a = Session::new();
        a.episodes.push(entry("e1", None, "ann"));
        let mut b = Session::new();
        let mut e = entry("e1", None, "bob");
        e.set_notes("the arrow is fine");
        b.episodes.push(e.clone());
        let (m, r) = merge(&[("a".into(), a), ("b".into(), b)]);
        assert_eq!(r.variants, 1);
        let v = &m.episodes[0].merged_variants[0];
        assert_eq!((v.source.as_str(), v.entry.as_ref()), ("b", &e));
    }
}

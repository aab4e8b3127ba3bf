//! The labelling workflow across files: merging N sessions loses nothing.

use lilac_core::labels::merge::merge;
use lilac_core::labels::EntryKey;
use lilac_core::rng::Rng;
use lilac_core::session::{EditKind, EpisodeSession, LabelState, Session};
use lilac_core::{Arrow, PromptErrorLabel};

/// A random session over episodes `ep0..ep(n-1)` of one set: some entries missing, labelled with one of
/// a few labels, some with arrow edits or notes.
fn random_session(rng: &mut Rng, who: &str, n: usize) -> Session {
    let mut s = Session::new();
    for i in 0..n {
        if rng.chance(0.2) {
            continue;
        }
        let mllm = Arrow::new([i as f64, 1.0], [i as f64 + 10.0, 1.0]);
        let mut e = EpisodeSession::new(
            &format!("/home/{who}/sets/bench"),
            &format!("ep{i}"),
            Some(mllm),
            "push it",
        );
        if rng.chance(0.8) {
            let l = PromptErrorLabel::ALL[rng.below(3)];
            e.label_as(l, who, rng.chance(0.1));
        }
        if rng.chance(0.2) {
            e.edit_arrow(
                EditKind::MoveEnd,
                Some(Arrow::new([0.0, 0.0], [(100.0 * rng.f64()).round(), 2.0])),
            );
        }
        if rng.chance(0.2) {
            e.set_notes(&format!("{who} says {i}"));
        }
        s.episodes.push(e);
    }
    s
}

#[test]
fn merging_keeps_every_entry_label_and_edit() {
    let mut rng = Rng::new(3);
    let names = ["ann.json", "bob.json", "cem.json"];
    let files: Vec<(String, Session)> = names
        .iter()
        .map(|n| (n.to_string(), random_session(&mut rng, n, 60)))
        .collect();
    let (merged, report) = merge(&files);
    assert_eq!(report.files, 3);
    assert!(report.disputed > 0 && report.agreed > 0, "{report:?}");
    for (name, s) in &files {
        for e in &s.episodes {
            let key = EntryKey::of(e);
            let m = merged
                .episodes
                .iter()
                .find(|m| EntryKey::of(m) == key)
                .unwrap_or_else(|| panic!("{name}: {key:?} lost"));
            // The entry's work is either the merged entry's own or kept as a variant from this file.
            let same =
                m.edited_arrow == e.edited_arrow && m.history == e.history && m.notes == e.notes;
            let kept = m
                .merged_variants
                .iter()
                .any(|v| v.source == *name && *v.entry == *e);
            assert!(same || kept, "{name}: edits of {key:?} lost");
            // The label is the merged label, or among the competing ones with its file and annotator.
            if let Some(l) = e.error_label {
                let recorded = m
                    .competing_labels
                    .iter()
                    .any(|r| r.label == l && r.source == *name && r.annotator == e.annotator);
                assert!(
                    recorded || m.error_label == Some(l),
                    "{name}: label of {key:?} lost"
                );
            }
            if m.state == LabelState::Disputed {
                let first = m.competing_labels[0].label;
                assert!(m.competing_labels.iter().any(|r| r.label != first));
                assert_eq!(m.error_label, None);
            }
        }
    }
    // Every episode appears once.
    let mut keys: Vec<EntryKey> = merged.episodes.iter().map(EntryKey::of).collect();
    let n = keys.len();
    keys.sort();
    keys.dedup();
    assert_eq!(keys.len(), n);
    assert_eq!(n, report.entries);
    // The merged session saves and loads as a valid session.
    let text = merged.to_json_string();
    let back = Session::from_json_str(&text, std::path::Path::new("m.json")).unwrap();
    assert_eq!(back, merged);

    // Merging the merge with one of its inputs again keeps the disputes.
    let (again, r2) = merge(&[("m.json".into(), merged.clone()), files[0].clone()]);
    assert_eq!(r2.entries, report.entries);
    assert!(
        again
            .episodes
            .iter()
            .filter(|e| e.state == LabelState::Disputed)
            .count()
            >= report.disputed
    );
}

//! Agreement between two annotators' labels: Cohen's κ over the episodes both labelled, agreement per
//! category, the confusion matrix and the list of disagreeing episodes.
//!
//! With `n` items, `n_ij` the count labelled `i` by A and `j` by B, observed agreement is
//! `p_o = Σ_i n_ii / n` and chance agreement `p_e = Σ_i (n_i· / n)(n_·i / n)`;
//! `κ = (p_o − p_e) / (1 − p_e)` (1: perfect, 0: chance, < 0: worse than chance). κ is undefined when
//! `p_e = 1` (both used one and the same category throughout) and is then `None`.
//! Per category, the *specific agreement* is `2 n_kk / (n_k· + n_·k)` and the category's own κ is that of
//! the binary "k or not k" table.

use serde::Serialize;

use super::{labels_by_key, EntryKey, PAPER_ORDER};
use crate::session::Session;
use crate::visual_prompt::PromptErrorLabel;

/// One category's agreement.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CategoryAgreement {
    pub label: PromptErrorLabel,
    /// Items A gave this label.
    pub count_a: u64,
    /// Items B gave this label.
    pub count_b: u64,
    /// Items both gave this label.
    pub both: u64,
    /// `2 both / (count_a + count_b)`; `None` when neither used it.
    pub specific_agreement: Option<f64>,
    /// κ of the binary table "this label or not".
    pub kappa: Option<f64>,
}

/// An episode the two label differently.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Disagreement {
    pub set_name: String,
    pub episode_id: String,
    pub label_a: PromptErrorLabel,
    pub label_b: PromptErrorLabel,
}

/// The agreement of two label sets.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Agreement {
    /// Episodes both labelled.
    pub items: u64,
    /// Labelled only in A / only in B (not counted in κ).
    pub only_a: u64,
    pub only_b: u64,
    pub observed: f64,
    pub expected: f64,
    pub kappa: Option<f64>,
    /// In [`PAPER_ORDER`].
    pub per_category: Vec<CategoryAgreement>,
    /// `confusion[i][j]`: A said `PAPER_ORDER[i]`, B said `PAPER_ORDER[j]`.
    pub confusion: Vec<Vec<u64>>,
    pub disagreements: Vec<Disagreement>,
}

/// κ from the observed and chance agreement.
fn kappa_of(observed: f64, expected: f64) -> Option<f64> {
    let denom = 1.0 - expected;
    (denom > 1e-12).then(|| (observed - expected) / denom)
}

/// κ and agreement of paired labels.
pub fn agreement_of_pairs(
    pairs: &[(EntryKey, PromptErrorLabel, PromptErrorLabel)],
    only_a: u64,
    only_b: u64,
) -> Agreement {
    let k = PAPER_ORDER.len();
    let mut confusion = vec![vec![0u64; k]; k];
    let mut disagreements = Vec::new();
    for (key, a, b) in pairs {
        confusion[super::paper_index(*a)][super::paper_index(*b)] += 1;
        if a != b {
            disagreements.push(Disagreement {
                set_name: key.set_name.clone(),
                episode_id: key.episode_id.clone(),
                label_a: *a,
                label_b: *b,
            });
        }
    }
    let n = pairs.len() as u64;
    let nf = n as f64;
    let row = |i: usize| confusion[i].iter().sum::<u64>();
    let col = |j: usize| confusion.iter().map(|r| r[j]).sum::<u64>();
    let (observed, expected) = if n == 0 {
        (f64::NAN, f64::NAN)
    } else {
        let diag: u64 = (0..k).map(|i| confusion[i][i]).sum();
        let pe: f64 = (0..k)
            .map(|i| (row(i) as f64 / nf) * (col(i) as f64 / nf))
            .sum();
        (diag as f64 / nf, pe)
    };
    let kappa = if n == 0 {
        None
    } else {
        kappa_of(observed, expected)
    };
    let per_category = (0..k)
        .map(|i| {
            let (ca, cb, both) = (row(i), col(i), confusion[i][i]);
            let specific_agreement = (ca + cb > 0).then(|| 2.0 * both as f64 / (ca + cb) as f64);
            // Binary table: yes/yes = both, yes/no = ca - both, no/yes = cb - both.
            let kappa = if n == 0 {
                None
            } else {
                let no_no = n + both - ca - cb;
                let po = (both + no_no) as f64 / nf;
                let (pa, pb) = (ca as f64 / nf, cb as f64 / nf);
                kappa_of(po, pa * pb + (1.0 - pa) * (1.0 - pb))
            };
            CategoryAgreement {
                label: PAPER_ORDER[i],
                count_a: ca,
                count_b: cb,
                both,
                specific_agreement,
                kappa,
            }
        })
        .collect();
    Agreement {
        items: n,
        only_a,
        only_b,
        observed,
        expected,
        kappa,
        per_category,
        confusion,
        disagreements,
    }
}

/// The agreement of two sessions over the episodes both labelled.
pub fn agreement(a: &Session, b: &Session) -> Agreement {
    let la = labels_by_key(a);
    let lb = labels_by_key(b);
    let mut pairs = Vec::new();
    let mut only_a = 0;
    for (key, label_a) in &la {
        match lb.get(key) {
            Some(label_b) => pairs.push((key.clone(), *label_a, *label_b)),
            None => only_a += 1,
        }
    }
    let only_b = lb.keys().filter(|k| !la.contains_key(*k)).count() as u64;
    agreement_of_pairs(&pairs, only_a, only_b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::session::EpisodeSession;
    use PromptErrorLabel as L;

    fn session(labels: &[L]) -> Session {
        let mut s = Session::new();
        for (i, l) in labels.iter().enumerate() {
            let mut e = EpisodeSession::new("/x/set", &format!("ep{i}"), None, "x");
            e.label_as(*l, "a", false);
            s.episodes.push(e);
        }
        s
    }

    fn close(a: Option<f64>, b: f64) -> bool {
        a.is_some_and(|a| (a - b).abs() < 1e-12)
    }

    #[test]
    fn perfect_agreement_is_one() {
        let labels = [L::Ok, L::OverlyShort, L::Invalid, L::Ok];
        let r = agreement(&session(&labels), &session(&labels));
        assert_eq!(r.items, 4);
        assert!(close(r.kappa, 1.0), "{:?}", r.kappa);
        assert!(r.disagreements.is_empty());
        assert_eq!(r.confusion[6][6], 2);
    }

    #[test]
    fn chance_level_agreement_is_zero() {
        // p_o = 1/2, p_e = 1/2·1/2 + 1/2·1/2 = 1/2.
        let a = session(&[L::Ok, L::Ok, L::Invalid, L::Invalid]);
        let b = session(&[L::Ok, L::Invalid, L::Ok, L::Invalid]);
        let r = agreement(&a, &b);
        assert!(close(Some(r.observed), 0.5) && close(Some(r.expected), 0.5));
        assert!(close(r.kappa, 0.0), "{:?}", r.kappa);
        assert_eq!(r.disagreements.len(), 2);
        assert_eq!(r.disagreements[0].episode_id, "ep1");
    }

    #[test]
    fn systematic_disagreement_is_negative() {
        // p_o = 0, p_e = 1/2: κ = −1.
        let a = session(&[L::Ok, L::ReversedDirection]);
        let b = session(&[L::ReversedDirection, L::Ok]);
        assert!(close(agreement(&a, &b).kappa, -1.0));
    }

    #[test]
    fn textbook_two_by_two() {
        // 50 items: yes/yes 20, yes/no 5, no/yes 10, no/no 15. p_o = 0.7, p_e = 0.5·0.6 + 0.5·0.4 = 0.5,
        // κ = 0.4. "yes" = overly short, "no" = correct.
        let mut la = Vec::new();
        let mut lb = Vec::new();
        for (n, a, b) in [
            (20, L::OverlyShort, L::OverlyShort),
            (5, L::OverlyShort, L::Ok),
            (10, L::Ok, L::OverlyShort),
            (15, L::Ok, L::Ok),
        ] {
            la.extend(std::iter::repeat_n(a, n));
            lb.extend(std::iter::repeat_n(b, n));
        }
        let r = agreement(&session(&la), &session(&lb));
        assert!(close(Some(r.observed), 0.7));
        assert!(close(r.kappa, 0.4), "{:?}", r.kappa);
        let short = &r.per_category[1];
        assert_eq!((short.count_a, short.count_b, short.both), (25, 30, 20));
        // Specific agreement 2·20 / (25 + 30); the binary κ equals the overall κ for two categories.
        assert!(close(short.specific_agreement, 40.0 / 55.0));
        assert!(close(short.kappa, 0.4));
        assert_eq!(r.per_category[0].specific_agreement, None);
        assert_eq!(r.confusion[1][6], 5);
        assert_eq!(r.confusion[6][1], 10);
    }

    #[test]
    fn only_shared_items_count_and_one_category_is_undefined() {
        let a = session(&[L::Ok, L::Ok, L::Ok]);
        let mut b = session(&[L::Ok, L::Ok]);
        b.episodes[0].episode_id = "other".into();
        let r = agreement(&a, &b);
        assert_eq!((r.items, r.only_a, r.only_b), (1, 2, 1));
        assert_eq!(r.kappa, None, "p_e = 1: κ undefined");
        assert!(close(Some(r.observed), 1.0));
    }
}

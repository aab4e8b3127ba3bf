//! The labelling queue's logic, shared by any front end: which episodes to show, in which order.
//!
//! A queue is built over the open set's episodes, each with its session entry (if any), its task tag, an
//! automatic pre-label (the top reason of the suspicion ranking, or a recorded category) and its
//! suspicion score. Filters keep episodes by label state, pre-label and task; the order is by suspicion,
//! worst first (ties by position in the set), or the set's own order when no score is known.
//! A rejected label's entry is back in `todo`, so it reappears in a to-do queue with its review comment.

use crate::session::LabelState;

/// One episode as the queue sees it.
#[derive(Clone, Debug, PartialEq)]
pub struct QueueItem {
    pub episode_id: String,
    pub state: LabelState,
    pub task: Option<String>,
    /// An automatic pre-label (free text, e.g. a signal name or a category).
    pub pre_label: Option<String>,
    /// Suspicion score in [0, 1], if ranked.
    pub score: Option<f64>,
}

/// Which episodes a queue holds (`None`: any).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct QueueFilter {
    pub states: Option<Vec<LabelState>>,
    pub pre_label: Option<String>,
    pub task: Option<String>,
}

impl QueueFilter {
    /// The to-do queue (not yet labelled, or rejected).
    pub fn todo() -> Self {
        Self {
            states: Some(vec![LabelState::Todo]),
            ..Self::default()
        }
    }

    /// The review pass: labelled, not yet reviewed.
    pub fn review() -> Self {
        Self {
            states: Some(vec![LabelState::Labelled]),
            ..Self::default()
        }
    }

    /// The disputed queue.
    pub fn disputed() -> Self {
        Self {
            states: Some(vec![LabelState::Disputed]),
            ..Self::default()
        }
    }

    pub fn accepts(&self, item: &QueueItem) -> bool {
        self.states.as_ref().is_none_or(|s| s.contains(&item.state))
            && self
                .pre_label
                .as_ref()
                .is_none_or(|p| item.pre_label.as_ref() == Some(p))
            && self
                .task
                .as_ref()
                .is_none_or(|t| item.task.as_ref() == Some(t))
    }
}

/// Indices into `items` of the queue: filtered, worst suspicion first, unscored last in set order.
pub fn build_queue(items: &[QueueItem], filter: &QueueFilter) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..items.len())
        .filter(|i| filter.accepts(&items[*i]))
        .collect();
    idx.sort_by(|a, b| {
        let sa = items[*a].score.filter(|s| s.is_finite());
        let sb = items[*b].score.filter(|s| s.is_finite());
        match (sa, sb) {
            (Some(x), Some(y)) => y.total_cmp(&x),
            (Some(_), None) => std::cmp::Ordering::Less,
            (None, Some(_)) => std::cmp::Ordering::Greater,
            (None, None) => std::cmp::Ordering::Equal,
        }
        .then(a.cmp(b))
    });
    idx
}

/// The position after `pos` in a queue of `len` (stays at the end); `None` for an empty queue.
pub fn next_position(pos: Option<usize>, len: usize) -> Option<usize> {
    if len == 0 {
        return None;
    }
    Some(pos.map_or(0, |p| (p + 1).min(len - 1)))
}

/// The position before `pos` (stays at the start); `None` for an empty queue.
pub fn previous_position(pos: Option<usize>, len: usize) -> Option<usize> {
    if len == 0 {
        return None;
    }
    Some(pos.map_or(0, |p| p.saturating_sub(1).min(len - 1)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn item(id: &str, state: LabelState, task: &str, score: Option<f64>) -> QueueItem {
        QueueItem {
            episode_id: id.into(),
            state,
            task: Some(task.into()),
            pre_label: score.filter(|s| *s > 0.5).map(|_| "suspicious".into()),
            score,
        }
    }

    #[test]
    fn filters_and_suspicion_order() {
        let items = vec![
            item("a", LabelState::Todo, "pick", Some(0.2)),
            item("b", LabelState::Todo, "push_left", Some(0.9)),
            item("c", LabelState::Labelled, "pick", Some(0.95)),
            item("d", LabelState::Todo, "pick", None),
            item("e", LabelState::Disputed, "pick", Some(0.1)),
            item("f", LabelState::Todo, "pick", Some(0.9)),
        ];
        assert_eq!(build_queue(&items, &QueueFilter::todo()), vec![1, 5, 0, 3]);
        assert_eq!(build_queue(&items, &QueueFilter::review()), vec![2]);
        assert_eq!(build_queue(&items, &QueueFilter::disputed()), vec![4]);
        let pick = QueueFilter {
            task: Some("pick".into()),
            ..QueueFilter::todo()
        };
        assert_eq!(build_queue(&items, &pick), vec![5, 0, 3]);
        let flagged = QueueFilter {
            pre_label: Some("suspicious".into()),
            ..QueueFilter::default()
        };
        assert_eq!(build_queue(&items, &flagged), vec![2, 1, 5]);
        assert_eq!(build_queue(&items, &QueueFilter::default()).len(), 6);
    }

    #[test]
    fn stepping_stays_inside() {
        assert_eq!(next_position(None, 3), Some(0));
        assert_eq!(next_position(Some(1), 3), Some(2));
        assert_eq!(next_position(Some(2), 3), Some(2));
        assert_eq!(previous_position(Some(0), 3), Some(0));
        assert_eq!(previous_position(Some(5), 3), Some(2));
        assert_eq!(next_position(Some(0), 0), None);
    }
}

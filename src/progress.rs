//! How far the long steps of preparing a frame have come — the octree build and the exact
//! selection's sweep, each a minute on a gigavoxel and more out of core — for a progress display
//! (the CLI's bar). Process-wide counters, so no caller threads a handle through: each running step
//! adds its work to its step's total and its progress to its done count, and takes both back when it
//! ends, so a step's counters read 0 and 0 when none runs.

use std::sync::atomic::{AtomicU64, Ordering};

/// A step that reports its progress.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    /// Fitting the octree's nodes ([`crate::tree::BonTree::build`]).
    Build,
    /// The selection's sweep over the nodes at a zero error budget ([`crate::selection`]).
    Select,
}

impl Step {
    /// What a display calls it.
    pub fn label(self) -> &'static str {
        match self {
            Step::Build => "building the octree",
            Step::Select => "selecting regions",
        }
    }
}

const STEPS: [Step; 2] = [Step::Build, Step::Select];
static DONE: [AtomicU64; 2] = [const { AtomicU64::new(0) }; 2];
static TOTAL: [AtomicU64; 2] = [const { AtomicU64::new(0) }; 2];

/// The step running now (the first, if several), with its work done and its total.
pub fn current() -> Option<(Step, u64, u64)> {
    STEPS.iter().enumerate().find_map(|(i, &s)| {
        let total = TOTAL[i].load(Ordering::Relaxed);
        (total > 0).then(|| (s, DONE[i].load(Ordering::Relaxed).min(total), total))
    })
}

/// One running step's share of the counters, taken back when it is dropped.
pub(crate) struct Task {
    step: usize,
    total: u64,
}

impl Task {
    pub(crate) fn start(step: Step, total: usize) -> Task {
        let step = step as usize;
        TOTAL[step].fetch_add(total as u64, Ordering::Relaxed);
        Task { step, total: total as u64 }
    }

    /// `n` more units of the step done (callable from any thread).
    pub(crate) fn advance(&self, n: usize) {
        DONE[self.step].fetch_add(n as u64, Ordering::Relaxed);
    }
}

impl Drop for Task {
    fn drop(&mut self) {
        // As if the step had never run: its total off, and as much done (all of it, unless it ended
        // early, when the rest of the count is another task's).
        TOTAL[self.step].fetch_sub(self.total, Ordering::Relaxed);
        let _ =
            DONE[self.step].fetch_update(Ordering::Relaxed, Ordering::Relaxed, |d| Some(d.saturating_sub(self.total)));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A task's work shows in its step's counters while it runs and is gone when it ends (a task far
    /// larger than any other, so builds in other tests running at once cannot hide it).
    #[test]
    fn a_task_counts_while_it_runs_and_not_after() {
        let big = 1u64 << 40;
        let read = |c: &[AtomicU64; 2]| c[Step::Select as usize].load(Ordering::Relaxed);
        let task = Task::start(Step::Select, big as usize);
        task.advance(big as usize / 2);
        assert!(read(&TOTAL) >= big && read(&DONE) >= big / 2);
        assert!(current().is_some_and(|(_, done, total)| done <= total));
        drop(task);
        assert!(read(&TOTAL) < big / 2 && read(&DONE) < big / 2);
    }
}

//! Where fitting progress goes: every Levenberg-Marquardt iteration is a `tracing` debug event
//! (`RUST_LOG=debug` shows them), and while a command has installed a progress bar on the
//! current thread ([`BarGuard`]), the bar shows the model being fitted, the iteration and the
//! cost. `identify` installs an [`indicatif`] bar, which draws only on a terminal; off a
//! terminal nothing but the log lines remain.

use indicatif::ProgressBar;
use std::cell::RefCell;

thread_local! {
    static BAR: RefCell<Option<ProgressBar>> = const { RefCell::new(None) };
}

/// Shows progress on `bar` (for fits on this thread) until dropped.
pub struct BarGuard {
    previous: Option<ProgressBar>,
}

impl BarGuard {
    /// Installs `bar` for fits on the current thread.
    pub fn install(bar: ProgressBar) -> Self {
        let previous = BAR.with(|b| b.replace(Some(bar)));
        Self { previous }
    }
}

impl Drop for BarGuard {
    fn drop(&mut self) {
        let previous = self.previous.take();
        BAR.with(|b| *b.borrow_mut() = previous);
    }
}

/// A fit of `label` starts, with at most `max_iterations` iterations.
pub fn start(label: &str, max_iterations: usize) {
    BAR.with(|b| {
        if let Some(bar) = &*b.borrow() {
            bar.set_length(max_iterations as u64);
            bar.set_position(0);
            bar.set_message(label.to_string());
        }
    });
}

/// One accepted Levenberg-Marquardt step of the fit of `label`.
pub fn iteration(label: &str, iteration: usize, cost: f64, lambda: f64) {
    tracing::debug!("{label}: LM iteration {iteration}, cost {cost:.6e}, lambda {lambda:.1e}");
    BAR.with(|b| {
        if let Some(bar) = &*b.borrow() {
            bar.set_position(iteration as u64);
            bar.set_message(format!("{label}: cost {cost:.3e}"));
        }
    });
}

/// Runs `f` with the bar (if any) hidden, so that a log line does not tear it.
pub fn suspend<R>(f: impl FnOnce() -> R) -> R {
    let bar = BAR.with(|b| b.borrow().clone());
    match bar {
        Some(bar) => bar.suspend(f),
        None => f(),
    }
}

/// Clears the bar (the fits are done).
pub fn finish() {
    BAR.with(|b| {
        if let Some(bar) = &*b.borrow() {
            bar.finish_and_clear();
        }
    });
}

//! Listen before talk: before its first frame, activation listens for another master and
//! refuses, having sent nothing, when it hears one. A second daemon's first frame (its NMT
//! start, its zero-force RPDO) would make the running daemon latch a fault in mid-cut; heard
//! first, the newcomer alone stops.

use super::SocketCanHal;
use crate::can::io::CanIo;
use crate::can::{CanFault, MasterFrame};
use crate::{RtError, SetupError};

/// The listen lasts at least this many loop periods: a running master sends a SYNC (SYNC
/// cycle) or an RPDO (probe-timed cycle) every period, so even a few of its cycles missed
/// leave some to hear.
const LISTEN_CYCLES: u64 = 3;

/// What the listen heard of another master.
#[derive(Debug, Default, Clone, Copy)]
struct Heard {
    /// The first such frame, as the fault it stands for, and how far into the listen, ns.
    first: Option<(CanFault, u64)>,
    /// Frames heard per kind, in the order of [`KINDS`].
    counts: [u32; KINDS.len()],
}

/// The kinds of another master's frames, with the names the refusal counts them by.
const KINDS: [(MasterFrame, &str); 4] = [
    (MasterFrame::Sync, "SYNC"),
    (MasterFrame::Rpdo, "RPDO"),
    (MasterFrame::Nmt, "NMT"),
    (MasterFrame::SyncAnswer, "probe TPDO answering a SYNC"),
];

impl Heard {
    /// Another master's frame, `fault` as the session saw it, `after_ns` into the listen.
    fn note(&mut self, fault: CanFault, after_ns: u64) {
        self.first.get_or_insert((fault, after_ns));
        let CanFault::ForeignMaster { frame, .. } = fault else {
            return;
        };
        if let Some(i) = KINDS.iter().position(|&(kind, _)| kind == frame) {
            self.counts[i] = self.counts[i].saturating_add(1);
        }
    }

    /// "SYNC 52, RPDO 51": the kinds heard, with their counts.
    fn counts_text(&self) -> String {
        KINDS
            .iter()
            .zip(self.counts)
            .filter(|&(_, n)| n > 0)
            .map(|(&(_, name), n)| format!("{name} {n}"))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

impl<I: CanIo> SocketCanHal<I> {
    /// How long activation listens before its first frame: max(`LISTEN_CYCLES` loop
    /// periods, one heartbeat period), ns (a SYNC cycle without a loop rate set: the heartbeat
    /// period). The nodes' heartbeats come within it, so the wait for them after it is short.
    pub fn listen_window_ns(&self) -> u64 {
        let cycles = self.session.loop_period_ns().saturating_mul(LISTEN_CYCLES);
        cycles.max(u64::from(self.config.heartbeat_period_ms) * 1_000_000)
    }

    /// Activation step 0: listens for the whole window, sending nothing, and refuses when it
    /// heard another master's SYNC, RPDO or NMT, or a TPDO answering a SYNC (this daemon sent
    /// none yet). Any other fault heard ends activation too, with nothing sent. Only after a
    /// quiet window may this backend send (`listened`); `can.listen_before_talk = false`
    /// (tests) skips it.
    pub(super) fn listen_before_talk(&mut self) -> Result<(), SetupError> {
        if !self.config.listen_before_talk {
            self.listened = true;
            return Ok(());
        }
        let window_ns = self.listen_window_ns();
        let started_ns = self.io.as_ref().map_or(0, |io| io.now_ns());
        let mut heard = Heard::default();
        self.handle_frames_for(
            window_ns,
            |_| false,
            |outcome, now_ns| match outcome.as_ref().err().and_then(CanFault::of) {
                Some(fault @ CanFault::ForeignMaster { .. }) => {
                    heard.note(fault, now_ns.saturating_sub(started_ns));
                    Ok(())
                }
                _ => outcome.map(|_| ()),
            },
        )
        .map_err(|e| {
            self.setup_error_from(e, "listening for another master before the first frame")
        })?;
        match heard.first {
            None => {
                self.listened = true;
                Ok(())
            }
            Some((fault, after_ns)) => Err(self.refusal(&heard, fault, window_ns, after_ns)),
        }
    }

    /// The refusal after a listen of `window_ns` that `heard` another master, first `fault`
    /// `after_ns` in: what it heard, and that nothing was sent.
    fn refusal(&self, heard: &Heard, fault: CanFault, window_ns: u64, after_ns: u64) -> SetupError {
        let ms = |ns: u64| ns as f64 * 1e-6;
        let what = format!(
            "refused before its first frame, having sent nothing (the running master keeps control): in its {:.0} ms listen it heard {}, the first {:.1} ms in",
            ms(window_ns),
            heard.counts_text(),
            ms(after_ns)
        );
        self.setup_error_from(RtError::from(fault), &what)
    }
}

#[cfg(test)]
mod tests;

//! The probe-timed read: no SYNC; the probe's own clock paces the loop, and `read` waits for
//! the TPDO within its window.

use super::SocketCanHal;
use crate::can::io::CanIo;
use crate::can::session;
use crate::{Reading, RtError};

impl<I: CanIo> SocketCanHal<I> {
    /// Probe-timed cycle: handle frames until this cycle's TPDO, or its window closes (a
    /// missed cycle: the readings are not fresh, and a streak is the loss of the probe's
    /// clock).
    pub(super) fn read_probe_timed(&mut self, out: &mut Reading) -> Result<(), RtError> {
        if !self.session.probe_read_begun() {
            let begun = self.open_io()?.now_ns();
            self.session.probe_read_begins(begun);
        }
        let mut drained_at_deadline = false;
        loop {
            if self.take_queued_samples(out)? {
                let now = self.open_io()?.now_ns();
                self.session.check_heartbeats(now)?;
                return Ok(());
            }
            let now = self.open_io()?.now_ns();
            let deadline = self.session.probe_deadline_ns();
            if now >= deadline && !drained_at_deadline {
                // The TPDO may have come between the drain above and the clock read (this
                // thread was preempted): look once more before calling the cycle missed.
                drained_at_deadline = true;
                continue;
            }
            if now >= deadline {
                self.session.probe_missed(now, self.started_ns)?;
                self.session.check_heartbeats(now)?;
                for axis in &mut out.axes {
                    axis.fresh = false;
                }
                return Ok(());
            }
            self.open_io()?
                .wait_until(deadline)
                .map_err(|errno| RtError::Io { errno })?;
        }
    }

    /// Handles every frame queued; returns whether one was a sample taken. When a newer sample
    /// is queued behind the one taken, it replaces it: after this thread was late (a TPDO that
    /// waited in the socket), the law answers the newest sample, not a backlog of stale ones
    /// one cycle each.
    fn take_queued_samples(&mut self, out: &mut Reading) -> Result<bool, RtError> {
        let Some(io) = self.io.as_mut() else {
            return Err(RtError::Io { errno: libc::EBADF });
        };
        let mut taken = false;
        while let Some(received) = io.try_recv().map_err(|errno| RtError::Io { errno })? {
            // The kernel's receive time where there is one: the TPDO's arrival, not the
            // time this thread got to it.
            let at = io.last_rx_timestamp_ns().unwrap_or_else(|| io.now_ns());
            if let Some(sample) = self.session.handle(&received, at)? {
                if taken {
                    self.session.note_superseded_sample();
                }
                taken = true;
                *out = session::reading_from(&sample);
                // The probe sampled, then put the TPDO on the wire.
                self.sample_ns = Some(at.saturating_sub(self.tpdo_wire_ns));
            }
        }
        Ok(taken)
    }

    /// The open socket.
    fn open_io(&mut self) -> Result<&mut I, RtError> {
        self.io.as_mut().ok_or(RtError::Io { errno: libc::EBADF })
    }
}

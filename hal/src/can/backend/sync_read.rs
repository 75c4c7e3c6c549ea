//! The sync-cycle read: SYNC out, then the probe's TPDO awaited until `tpdo_timeout_us`.

use super::SocketCanHal;
use crate::can::io::CanIo;
use crate::can::session;
use crate::{Reading, RtError};

impl<I: CanIo> SocketCanHal<I> {
    /// Sync cycle: handle what is queued, send SYNC, await the TPDO.
    pub(super) fn read_sync_cycle(&mut self, out: &mut Reading) -> Result<(), RtError> {
        self.drain()?;
        let frame = self.session.sync_frame();
        let io = self.io.as_mut().ok_or(RtError::Io { errno: libc::EBADF })?;
        Self::send(io, &frame)?;
        let sent_ns = io.now_ns();
        self.session.sync_sent();
        self.await_tpdo(sent_ns, out)?;
        // The probe samples as the SYNC reaches it.
        self.sample_ns = Some(sent_ns + self.sync_wire_ns);
        Ok(())
    }

    /// Handles every frame already queued; the first fault ends it (the rest stay queued).
    fn drain(&mut self) -> Result<(), RtError> {
        let Some(io) = self.io.as_mut() else {
            return Ok(());
        };
        while let Some(received) = io.try_recv().map_err(|errno| RtError::Io { errno })? {
            // A TPDO here is one nobody awaits: a fault, as is another master's frame.
            self.session.handle(&received, io.now_ns())?;
        }
        Ok(())
    }

    /// `read` after the SYNC went out at `sent_ns`: handle frames until the TPDO or the deadline.
    fn await_tpdo(&mut self, sent_ns: u64, out: &mut Reading) -> Result<(), RtError> {
        let deadline = sent_ns.saturating_add(self.tpdo_timeout_ns);
        let Some(io) = self.io.as_mut() else {
            return Err(RtError::Io { errno: libc::EBADF });
        };
        loop {
            while let Some(received) = io.try_recv().map_err(|errno| RtError::Io { errno })? {
                if let Some(sample) = self.session.handle(&received, io.now_ns())? {
                    self.session.check_heartbeats(io.now_ns())?;
                    *out = session::reading_from(&sample);
                    return Ok(());
                }
            }
            let now = io.now_ns();
            if now >= deadline {
                self.session.tpdo_timed_out();
                self.session.check_heartbeats(now)?;
                let waited_us = (now - sent_ns) / 1_000;
                return Err(RtError::ProbeTimeout {
                    waited_us: u32::try_from(waited_us).unwrap_or(u32::MAX),
                });
            }
            io.wait_until(deadline)
                .map_err(|errno| RtError::Io { errno })?;
        }
    }
}

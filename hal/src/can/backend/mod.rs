//! [`SocketCanHal`]: the [`Hal`] backend for the probe and amplifier nodes on a SocketCAN
//! interface.
//!
//! | call | what goes on the bus | bounded by |
//! | --- | --- | --- |
//! | `configure` | nothing: opens the raw socket (CAN FD when `fd`), non-blocking, not receiving its own frames, receive filters for exactly the TPDO, both heartbeats, both EMCYs and the master's frames (SYNC, RPDO, NMT: another master's), error frames for bus off, controller problems and TX timeouts | - |
//! | `activate` | nothing for max(3 loop periods, `heartbeat_period_ms`) while it listens for another master (refused, with nothing sent, when it hears one); then waits for a heartbeat of each node, NMT start to each, waits for both to report operational, then a disabled zero-force RPDO (also when activation fails) | `heartbeat_timeout_ms` per wait |
//! | `read` | handles what is queued, sends SYNC, waits for the TPDO, then checks the heartbeats | `tpdo_timeout_us` after the SYNC |
//! | `write` | the RPDO (force, enable, counter) | never waits: a full queue is [`CanFault::TxQueueFull`] |
//! | `safe_stop` | a disabled zero-force RPDO (nothing before activation's listen passed) | never waits |
//! | `deactivate` | a disabled zero-force RPDO, NMT stop to each node, closes the socket | - |
//!
//! `read`, `write` and `safe_stop` allocate nothing: frames are fixed-size stack values built
//! by the codec, the socket calls are single system calls (see [`super::io`]), and every
//! error is `Copy` data. The wait in `read` is a `ppoll` on the socket with the time left
//! until the deadline (SYNC sent + `tpdo_timeout_us`), re-armed after each frame that is not
//! the TPDO: the thread sleeps in the kernel, never spins, and never waits past the deadline.
//!
//! The protocol decisions (counters, heartbeats, EMCY, error frames) are [`CanSession`]'s;
//! this type only moves frames and keeps time, generic over [`CanIo`] so that the whole
//! backend runs over an in-memory bus in the tests.

mod activation;
mod listen;
mod probe_read;
mod sync_read;

use super::CanFault;
use super::codec::{NmtCommand, Node};
use super::config::CanConfig;
use super::io::{CanIo, SendError, SocketIo, SocketSetup};
use super::session::{self, CanSession, SessionStats};
use crate::{Command, ErrorKind, Hal, HalCall, Lifecycle, Reading, RtError, SetupError};

/// How a backend gets its [`CanIo`] at `configure`.
type Opener<I> = fn(&CanConfig, &[u32]) -> Result<I, String>;

/// The SocketCAN backend. See the module documentation for what each call does.
#[derive(Debug)]
pub struct SocketCanHal<I: CanIo = SocketIo> {
    config: CanConfig,
    session: CanSession,
    io: Option<I>,
    open: Opener<I>,
    state: Lifecycle,
    tpdo_timeout_ns: u64,
    heartbeat_timeout_ns: u64,
    started_ns: u64,
    /// Worst-case wire times of SYNC and TPDO, ns (the sampling instant from their times).
    sync_wire_ns: u64,
    tpdo_wire_ns: u64,
    /// This cycle's sampling instant, until its RPDO goes out.
    sample_ns: Option<u64>,
    /// The last cycle's sample-to-RPDO time, ns.
    sample_to_command_ns: Option<u64>,
    /// Whether this activation's listen before talk passed quietly: until then nothing is
    /// sent, not even the safe command.
    listened: bool,
}

impl SocketCanHal<SocketIo> {
    /// A backend for `config` (validated here; the errors name the `can.` keys). Nothing is
    /// opened until `configure`.
    pub fn new(config: &CanConfig) -> Result<Self, SetupError> {
        Self::build(config, None, open_socket)
    }
}

impl<I: CanIo> SocketCanHal<I> {
    /// A backend over an I/O that is already open (tests: an in-memory bus). `configure`
    /// uses it as it is; after `deactivate` it is gone and `configure` fails.
    pub fn with_io(config: &CanConfig, io: I) -> Result<Self, SetupError> {
        Self::build(config, Some(io), |_, _| {
            Err("this backend was given its I/O and cannot reopen it".to_owned())
        })
    }

    fn build(config: &CanConfig, io: Option<I>, open: Opener<I>) -> Result<Self, SetupError> {
        let session =
            CanSession::new(config).map_err(|e| SetupError::config(format!("CAN config: {e}")))?;
        Ok(SocketCanHal {
            config: config.clone(),
            session,
            io,
            open,
            state: Lifecycle::Unconfigured,
            tpdo_timeout_ns: u64::from(config.tpdo_timeout_us) * 1_000,
            heartbeat_timeout_ns: u64::from(config.heartbeat_timeout_ms) * 1_000_000,
            started_ns: 0,
            sync_wire_ns: wire_ns(config, |b| b.sync),
            tpdo_wire_ns: wire_ns(config, |b| b.tpdo),
            sample_ns: None,
            sample_to_command_ns: None,
            listened: false,
        })
    }

    /// The loop rate the probe's clock must keep in a probe-timed cycle (`can.cycle =
    /// "probe"`); required there before `activate`.
    pub fn set_loop_rate_hz(&mut self, loop_rate_hz: f64) {
        if loop_rate_hz.is_finite() && loop_rate_hz > 0.0 {
            self.session
                .set_loop_period_ns((1e9 / loop_rate_hz).round() as u64);
        }
    }

    /// What the protocol layer has seen (frames sent, accepted, dropped; for reports).
    pub fn stats(&self) -> SessionStats {
        let mut stats = self.session.stats();
        stats.receive_queue_drops = self.io.as_ref().map_or(0, |io| io.receive_queue_drops());
        stats
    }

    /// The I/O (tests).
    pub fn io(&self) -> Option<&I> {
        self.io.as_ref()
    }

    /// The I/O, mutably (tests).
    pub fn io_mut(&mut self) -> Option<&mut I> {
        self.io.as_mut()
    }

    /// `what` went wrong on this backend's interface (the text names it).
    fn setup_error(&self, kind: ErrorKind, what: &str) -> SetupError {
        SetupError::new(
            kind,
            format!("CAN interface {:?}: {what}", self.config.interface),
        )
    }

    /// The real-time error `e` while doing `what` on this backend's interface.
    fn setup_error_from(&self, e: RtError, what: &str) -> SetupError {
        SetupError::from(e).context(format!("CAN interface {:?}: {what}", self.config.interface))
    }

    /// Sends `frame` without waiting; a full queue is `TxQueueFull`.
    fn send(io: &mut I, frame: &super::RawFrame) -> Result<(), RtError> {
        io.send(frame).map_err(|e| match e {
            SendError::QueueFull => RtError::from(CanFault::TxQueueFull),
            SendError::Io(errno) => RtError::Io { errno },
        })
    }
}

/// The worst-case wire time of one of the cycle's frames, ns.
fn wire_ns(config: &CanConfig, which: fn(&super::CycleBudget) -> super::FrameBits) -> u64 {
    let budget = config.cycle_budget();
    (budget.duration_s(which(&budget)) * 1e9).round() as u64
}

/// Opens the socket of `config` receiving exactly `receive_ids` and the error frames the
/// session acts on.
fn open_socket(config: &CanConfig, receive_ids: &[u32]) -> Result<SocketIo, String> {
    SocketIo::open(&SocketSetup {
        interface: &config.interface,
        fd: config.fd,
        receive_ids: Some(receive_ids),
        error_mask: session::ERROR_MASK,
        time_dilation: config.time_dilation,
    })
}

impl<I: CanIo> Hal for SocketCanHal<I> {
    fn name(&self) -> &'static str {
        "socketcan"
    }

    fn device_paced(&self) -> bool {
        self.session.probe_timed()
    }

    fn configure(&mut self) -> Result<(), SetupError> {
        self.state
            .require(HalCall::Configure, Lifecycle::Unconfigured)?;
        if self.io.is_none() {
            let ids = self.session.receive_ids();
            let io =
                (self.open)(&self.config, &ids).map_err(|e| SetupError::new(ErrorKind::Io, e))?;
            self.io = Some(io);
        }
        self.state = Lifecycle::Inactive;
        Ok(())
    }

    fn activate(&mut self) -> Result<(), SetupError> {
        self.state.require(HalCall::Activate, Lifecycle::Inactive)?;
        if self.session.probe_timed() && self.session.loop_period_ns() == 0 {
            return Err(self.setup_error(
                ErrorKind::Config,
                "can.cycle = \"probe\" needs the loop rate the probe's clock keeps (SocketCanHal::set_loop_rate_hz)",
            ));
        }
        // Refused or failed while listening: nothing went out, and nothing may.
        self.listen_before_talk()?;
        if let Err(e) = self.await_heartbeats().and_then(|()| self.start_nodes()) {
            // Leave a zero command on the bus: a node that did start drives nothing, and
            // another master (CanFault::ForeignMaster) sees a second one and stops too.
            let _ = self.send_safe_command();
            return Err(e);
        }
        self.send_safe_command()
            .map_err(|e| self.setup_error_from(e, "sending the first (zero-force) RPDO"))?;
        let now = self.io.as_ref().map_or(0, |io| io.now_ns());
        self.session.start(now);
        self.started_ns = now;
        self.state = Lifecycle::Active;
        Ok(())
    }

    fn read(&mut self, out: &mut Reading) -> Result<(), RtError> {
        self.state.require(HalCall::Read, Lifecycle::Active)?;
        self.sample_ns = None;
        if self.session.probe_timed() {
            return self.read_probe_timed(out);
        }
        self.read_sync_cycle(out)
    }

    fn write(&mut self, command: &Command) -> Result<(), RtError> {
        self.state.require(HalCall::Write, Lifecycle::Active)?;
        self.sample_to_command_ns = None;
        let frame = match self.session.rpdo_frame(command) {
            Ok(frame) => frame,
            Err(e) => {
                // Nothing honest to send for a NaN: stop the actuators instead.
                let _ = self.send_safe_command();
                return Err(e);
            }
        };
        let io = self.io.as_mut().ok_or(RtError::Io { errno: libc::EBADF })?;
        Self::send(io, &frame)?;
        self.sample_to_command_ns = self.sample_ns.take().map(|t| io.now_ns().saturating_sub(t));
        self.session.rpdo_sent();
        Ok(())
    }

    fn sample_to_command_ns(&self) -> Option<u64> {
        self.sample_to_command_ns
    }

    fn backend_stats(&self) -> Option<crate::BackendStats> {
        Some(self.stats().figures())
    }

    fn safe_stop(&mut self) -> Result<(), RtError> {
        // Without a socket there is nothing to stop; before activation the nodes ignore PDOs
        // anyway, so the frame is harmless in any state.
        self.send_safe_command()
    }

    fn deactivate(&mut self) -> Result<(), SetupError> {
        let safe = self.send_safe_command();
        let mut stopped = Ok(());
        if self.state == Lifecycle::Active {
            for node in [Node::Probe, Node::Amplifier] {
                let frame = self.session.nmt_frame(NmtCommand::Stop, node);
                if let Some(io) = self.io.as_mut() {
                    let sent = Self::send(io, &frame);
                    if sent.is_ok() {
                        self.session.nmt_sent();
                    }
                    stopped = stopped.and(sent);
                }
            }
        }
        self.session.stop();
        self.io = None;
        self.listened = false;
        self.state = Lifecycle::Unconfigured;
        safe.and(stopped)
            .map_err(|e| self.setup_error_from(e, "deactivating (zero-force RPDO, NMT stop)"))
    }
}

#[cfg(test)]
mod tests;

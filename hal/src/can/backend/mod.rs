//! [`SocketCanHal`]: the [`Hal`] backend for the probe and amplifier nodes on a SocketCAN
//! interface.
//!
//! | call | what goes on the bus | bounded by |
//! | --- | --- | --- |
//! | `configure` | nothing: opens the raw socket (CAN FD when `fd`), non-blocking, not receiving its own frames, receive filters for exactly the TPDO, both heartbeats, both EMCYs and the master's frames (SYNC, RPDO, NMT: another master's), error frames for bus off, controller problems and TX timeouts | - |
//! | `activate` | waits for a heartbeat of each node, NMT start to each, waits for both to report operational, then a disabled zero-force RPDO (also when activation fails) | `heartbeat_timeout_ms` per wait |
//! | `read` | handles what is queued, sends SYNC, waits for the TPDO, then checks the heartbeats | `tpdo_timeout_us` after the SYNC |
//! | `write` | the RPDO (force, enable, counter) | never waits: a full queue is [`HalError::TxQueueFull`] |
//! | `safe_stop` | a disabled zero-force RPDO | never waits |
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

use super::codec::{NmtCommand, NmtState, Node};
use super::config::CanConfig;
use super::io::{CanIo, SendError, SocketIo, SocketSetup};
use super::session::{self, CanSession, SessionStats};
use crate::{Command, Hal, HalError, Lifecycle, Reading};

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
}

impl SocketCanHal<SocketIo> {
    /// A backend for `config` (validated here; the errors name the `can.` keys). Nothing is
    /// opened until `configure`.
    pub fn new(config: &CanConfig) -> Result<Self, HalError> {
        Self::build(config, None, open_socket)
    }
}

impl<I: CanIo> SocketCanHal<I> {
    /// A backend over an I/O that is already open (tests: an in-memory bus). `configure`
    /// uses it as it is; after `deactivate` it is gone and `configure` fails.
    pub fn with_io(config: &CanConfig, io: I) -> Result<Self, HalError> {
        Self::build(config, Some(io), |_, _| {
            Err("this backend was given its I/O and cannot reopen it".to_owned())
        })
    }

    fn build(config: &CanConfig, io: Option<I>, open: Opener<I>) -> Result<Self, HalError> {
        let session =
            CanSession::new(config).map_err(|e| HalError::Setup(format!("CAN config: {e}")))?;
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

    /// Probe-timed cycle: handle frames until this cycle's TPDO, or its window closes (a
    /// missed cycle: the readings are not fresh, and a streak is the loss of the probe's
    /// clock).
    fn read_probe_timed(&mut self, out: &mut Reading) -> Result<(), HalError> {
        let Some(io) = self.io.as_mut() else {
            return Err(HalError::Io { errno: libc::EBADF });
        };
        let mut drained_at_deadline = false;
        loop {
            while let Some(received) = io.try_recv().map_err(|errno| HalError::Io { errno })? {
                // The kernel's receive time where there is one: the TPDO's arrival, not the
                // time this thread got to it.
                let at = io.last_rx_timestamp_ns().unwrap_or_else(|| io.now_ns());
                if let Some(sample) = self.session.handle(&received, at)? {
                    *out = session::reading_from(&sample);
                    // The probe sampled, then put the TPDO on the wire.
                    self.sample_ns = Some(at.saturating_sub(self.tpdo_wire_ns));
                    self.take_newest_queued(out)?;
                    let io = self
                        .io
                        .as_mut()
                        .ok_or(HalError::Io { errno: libc::EBADF })?;
                    self.session.check_heartbeats(io.now_ns())?;
                    return Ok(());
                }
            }
            let now = io.now_ns();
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
            io.wait_until(deadline)
                .map_err(|errno| HalError::Io { errno })?;
        }
    }

    /// Probe-timed cycle, a sample just taken: frames still queued behind it are handled too,
    /// and a newer sample among them replaces it. After this thread was late (a TPDO that
    /// waited in the socket), the law answers the newest sample, not a backlog of stale ones
    /// one cycle each.
    fn take_newest_queued(&mut self, out: &mut Reading) -> Result<(), HalError> {
        let Some(io) = self.io.as_mut() else {
            return Err(HalError::Io { errno: libc::EBADF });
        };
        while let Some(received) = io.try_recv().map_err(|errno| HalError::Io { errno })? {
            let at = io.last_rx_timestamp_ns().unwrap_or_else(|| io.now_ns());
            if let Some(sample) = self.session.handle(&received, at)? {
                *out = session::reading_from(&sample);
                self.sample_ns = Some(at.saturating_sub(self.tpdo_wire_ns));
                self.session.note_superseded_sample();
            }
        }
        Ok(())
    }

    /// What the protocol layer has seen (frames sent, accepted, dropped; for reports).
    pub fn stats(&self) -> SessionStats {
        self.session.stats()
    }

    /// The I/O (tests).
    pub fn io(&self) -> Option<&I> {
        self.io.as_ref()
    }

    /// The I/O, mutably (tests).
    pub fn io_mut(&mut self) -> Option<&mut I> {
        self.io.as_mut()
    }

    fn setup_error(&self, what: &str) -> HalError {
        HalError::Setup(format!("CAN interface {:?}: {what}", self.config.interface))
    }

    /// Sends `frame` without waiting; a full queue is `TxQueueFull`.
    fn send(io: &mut I, frame: &super::RawFrame) -> Result<(), HalError> {
        io.send(frame).map_err(|e| match e {
            SendError::QueueFull => HalError::TxQueueFull,
            SendError::Io(errno) => HalError::Io { errno },
        })
    }

    /// Handles every frame already queued; the first fault ends it (the rest stay queued).
    fn drain(&mut self) -> Result<(), HalError> {
        let Some(io) = self.io.as_mut() else {
            return Ok(());
        };
        while let Some(received) = io.try_recv().map_err(|errno| HalError::Io { errno })? {
            // A TPDO here is one nobody awaits: a fault, as is another master's frame.
            self.session.handle(&received, io.now_ns())?;
        }
        Ok(())
    }

    /// Non-real-time: handles frames until `done` holds or `timeout_ns` has passed; whether
    /// `done` came.
    fn wait_for(
        &mut self,
        timeout_ns: u64,
        done: impl Fn(&CanSession) -> bool,
    ) -> Result<bool, HalError> {
        let Some(io) = self.io.as_mut() else {
            return Ok(false);
        };
        let deadline = io.now_ns().saturating_add(timeout_ns);
        loop {
            while let Some(received) = io.try_recv().map_err(|errno| HalError::Io { errno })? {
                self.session.handle(&received, io.now_ns())?;
            }
            if done(&self.session) {
                return Ok(true);
            }
            if io.now_ns() >= deadline {
                return Ok(false);
            }
            io.wait_until(deadline)
                .map_err(|errno| HalError::Io { errno })?;
        }
    }

    fn describe_node(&self, node: Node) -> String {
        let (node, id) = self.session.describe(node);
        format!("{node} node {id:#04x}")
    }

    /// Activation step 1: every node must be heard (any state) within the heartbeat timeout.
    fn await_heartbeats(&mut self) -> Result<(), HalError> {
        let nodes = [Node::Probe, Node::Amplifier];
        let heard = self.wait_for(self.heartbeat_timeout_ns, |s| {
            nodes.iter().all(|&n| s.heard_from(n))
        })?;
        if heard {
            return Ok(());
        }
        let silent = nodes
            .into_iter()
            .find(|&n| !self.session.heard_from(n))
            .unwrap_or(Node::Probe);
        Err(self.setup_error(&format!(
            "no heartbeat from the {} within heartbeat_timeout_ms = {} ms: is it powered, on this bus, and its heartbeat producer time set?",
            self.describe_node(silent),
            self.config.heartbeat_timeout_ms
        )))
    }

    /// Activation step 2: NMT start to each node, then both must report operational.
    fn start_nodes(&mut self) -> Result<(), HalError> {
        for node in [Node::Probe, Node::Amplifier] {
            let frame = self.session.nmt_frame(NmtCommand::Start, node);
            let sent = match self.io.as_mut() {
                Some(io) => Self::send(io, &frame),
                None => Err(HalError::Io { errno: libc::EBADF }),
            };
            sent.map_err(|e| {
                self.setup_error(&format!(
                    "sending NMT start to the {}: {e}",
                    self.describe_node(node)
                ))
            })?;
        }
        let operational = |s: &CanSession, n| s.node_state(n) == Some(NmtState::Operational);
        let started = self.wait_for(self.heartbeat_timeout_ns, |s| {
            operational(s, Node::Probe) && operational(s, Node::Amplifier)
        })?;
        if started {
            return Ok(());
        }
        let node = [Node::Probe, Node::Amplifier]
            .into_iter()
            .find(|&n| !operational(&self.session, n))
            .unwrap_or(Node::Probe);
        Err(self.setup_error(&format!(
            "the {} did not report operational within {} ms of NMT start (its last heartbeat said {:?})",
            self.describe_node(node),
            self.config.heartbeat_timeout_ms,
            self.session.node_state(node)
        )))
    }

    /// Sends the disabled zero-force RPDO.
    fn send_safe_command(&mut self) -> Result<(), HalError> {
        let frame = self.session.rpdo_frame(&Command::ZERO)?;
        let Some(io) = self.io.as_mut() else {
            return Ok(());
        };
        Self::send(io, &frame)?;
        self.session.rpdo_sent();
        Ok(())
    }

    /// `read` after the SYNC went out at `sent_ns`: handle frames until the TPDO or the deadline.
    fn await_tpdo(&mut self, sent_ns: u64, out: &mut Reading) -> Result<(), HalError> {
        let deadline = sent_ns.saturating_add(self.tpdo_timeout_ns);
        let Some(io) = self.io.as_mut() else {
            return Err(HalError::Io { errno: libc::EBADF });
        };
        loop {
            while let Some(received) = io.try_recv().map_err(|errno| HalError::Io { errno })? {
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
                return Err(HalError::ProbeTimeout {
                    waited_us: u32::try_from(waited_us).unwrap_or(u32::MAX),
                });
            }
            io.wait_until(deadline)
                .map_err(|errno| HalError::Io { errno })?;
        }
    }
}

/// The worst-case wire time of one of the cycle's frames, ns.
fn wire_ns(config: &CanConfig, which: fn(&super::CycleBudget) -> super::FrameBits) -> u64 {
    let budget = super::bus_load::cycle_budget(config);
    let nominal = f64::from(budget.rates.nominal_bit_per_s);
    let data = budget.rates.data_bit_per_s.map_or(nominal, f64::from);
    (which(&budget).duration_s(nominal, data) * 1e9).round() as u64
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

    fn configure(&mut self) -> Result<(), HalError> {
        self.state.require("configure", Lifecycle::Unconfigured)?;
        if self.io.is_none() {
            let ids = self.session.receive_ids();
            self.io = Some((self.open)(&self.config, &ids).map_err(HalError::Setup)?);
        }
        self.state = Lifecycle::Inactive;
        Ok(())
    }

    fn activate(&mut self) -> Result<(), HalError> {
        self.state.require("activate", Lifecycle::Inactive)?;
        if self.session.probe_timed() && self.session.loop_period_ns() == 0 {
            return Err(self.setup_error(
                "can.cycle = \"probe\" needs the loop rate the probe's clock keeps (SocketCanHal::set_loop_rate_hz)",
            ));
        }
        if let Err(e) = self.await_heartbeats().and_then(|()| self.start_nodes()) {
            // Leave a zero command on the bus: a node that did start drives nothing, and
            // another master (HalError::ForeignMaster) sees a second one and stops too.
            let _ = self.send_safe_command();
            return Err(e);
        }
        self.send_safe_command()
            .map_err(|e| self.setup_error(&format!("sending the first (zero-force) RPDO: {e}")))?;
        let now = self.io.as_ref().map_or(0, |io| io.now_ns());
        self.session.start(now);
        self.started_ns = now;
        self.state = Lifecycle::Active;
        Ok(())
    }

    fn read(&mut self, out: &mut Reading) -> Result<(), HalError> {
        self.state.require("read", Lifecycle::Active)?;
        self.sample_ns = None;
        if self.session.probe_timed() {
            return self.read_probe_timed(out);
        }
        self.drain()?;
        let frame = self.session.sync_frame();
        let io = self
            .io
            .as_mut()
            .ok_or(HalError::Io { errno: libc::EBADF })?;
        Self::send(io, &frame)?;
        let sent_ns = io.now_ns();
        self.session.sync_sent();
        self.await_tpdo(sent_ns, out)?;
        // The probe samples as the SYNC reaches it.
        self.sample_ns = Some(sent_ns + self.sync_wire_ns);
        Ok(())
    }

    fn write(&mut self, command: &Command) -> Result<(), HalError> {
        self.state.require("write", Lifecycle::Active)?;
        self.sample_to_command_ns = None;
        let frame = match self.session.rpdo_frame(command) {
            Ok(frame) => frame,
            Err(e) => {
                // Nothing honest to send for a NaN: stop the actuators instead.
                let _ = self.send_safe_command();
                return Err(e);
            }
        };
        let io = self
            .io
            .as_mut()
            .ok_or(HalError::Io { errno: libc::EBADF })?;
        Self::send(io, &frame)?;
        self.sample_to_command_ns = self.sample_ns.take().map(|t| io.now_ns().saturating_sub(t));
        self.session.rpdo_sent();
        Ok(())
    }

    fn sample_to_command_ns(&self) -> Option<u64> {
        self.sample_to_command_ns
    }

    fn safe_stop(&mut self) -> Result<(), HalError> {
        // Without a socket there is nothing to stop; before activation the nodes ignore PDOs
        // anyway, so the frame is harmless in any state.
        self.send_safe_command()
    }

    fn deactivate(&mut self) -> Result<(), HalError> {
        let safe = self.send_safe_command();
        let mut stopped = Ok(());
        if self.state == Lifecycle::Active {
            for node in [Node::Probe, Node::Amplifier] {
                let frame = self.session.nmt_frame(NmtCommand::Stop, node);
                if let Some(io) = self.io.as_mut() {
                    stopped = stopped.and(Self::send(io, &frame));
                }
            }
        }
        self.session.stop();
        self.io = None;
        self.state = Lifecycle::Unconfigured;
        safe.and(stopped)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::BusFault;
    use crate::can::codec::MessageKind;
    use crate::can::device::{DeviceEmulator, DeviceFaults, still_plant_spec};
    use crate::can::emulated_bus::{BusTiming, EmulatedBus};

    /// 2800 Hz in ns.
    const TICK_NS: u64 = 357_143;

    fn hal_over_bus(faults: DeviceFaults) -> SocketCanHal<EmulatedBus> {
        hal_with(faults, |_| {})
    }

    fn hal_with(
        faults: DeviceFaults,
        tweak: impl FnOnce(&mut EmulatedBus),
    ) -> SocketCanHal<EmulatedBus> {
        let config = CanConfig::default();
        let device =
            DeviceEmulator::new(&config, still_plant_spec(), faults, false).expect("valid config");
        let session = CanSession::new(&config).expect("valid config");
        let mut bus = EmulatedBus::new(
            device,
            &config,
            Some(&session.receive_ids()),
            BusTiming::of(&config, TICK_NS),
        );
        tweak(&mut bus);
        let mut hal = SocketCanHal::with_io(&config, bus).expect("valid config");
        hal.configure().expect("configure");
        hal.activate().expect("activate");
        hal
    }

    /// Runs read + write cycles until one fails; the error and in which call.
    fn run_until_error(
        hal: &mut SocketCanHal<EmulatedBus>,
        max_cycles: u32,
    ) -> Option<(u32, &'static str, HalError)> {
        let mut reading = Reading::default();
        let command = Command {
            force_n: [1.0, -1.0],
            enable: true,
        };
        for cycle in 0..max_cycles {
            if let Err(e) = hal.read(&mut reading) {
                return Some((cycle, "read", e));
            }
            if let Err(e) = hal.write(&command) {
                return Some((cycle, "write", e));
            }
        }
        None
    }

    /// A probe-timed backend (FD, arrival) over the in-memory bus, the probe's clock
    /// `drift_ppm` off 2800 Hz.
    fn probe_hal(faults: DeviceFaults, drift_ppm: f64) -> SocketCanHal<EmulatedBus> {
        let config = CanConfig {
            fd: true,
            cycle: crate::can::CycleMode::Probe,
            amplifier_apply: crate::can::AmplifierApply::Arrival,
            ..CanConfig::default()
        };
        config.validate().expect("a valid probe-timed config");
        let mut device =
            DeviceEmulator::new(&config, still_plant_spec(), faults, false).expect("valid config");
        device.set_probe_clock(TICK_NS, drift_ppm);
        let session = CanSession::new(&config).expect("valid config");
        let bus = EmulatedBus::new(
            device,
            &config,
            Some(&session.receive_ids()),
            BusTiming::of(&config, TICK_NS),
        );
        let mut hal = SocketCanHal::with_io(&config, bus).expect("valid config");
        hal.configure().expect("configure");
        assert!(hal.activate().is_err(), "no loop rate set");
        let mut hal = {
            let bus = hal.io.take().expect("still open");
            let mut fresh = SocketCanHal::with_io(&config, bus).expect("valid config");
            fresh.configure().expect("configure");
            fresh
        };
        hal.set_loop_rate_hz(1e9 / TICK_NS as f64);
        hal.activate().expect("activate");
        hal
    }

    /// Read + write cycles until one fails, counting the readings that were not fresh.
    fn run_probe_timed(
        hal: &mut SocketCanHal<EmulatedBus>,
        max_cycles: u32,
    ) -> (u32, Option<(u32, HalError)>) {
        let mut reading = Reading::default();
        let mut stale = 0;
        let command = Command {
            force_n: [1.0, -1.0],
            enable: true,
        };
        for cycle in 0..max_cycles {
            if let Err(e) = hal.read(&mut reading) {
                return (stale, Some((cycle, e)));
            }
            stale += u32::from(!reading.axes[0].fresh);
            if let Err(e) = hal.write(&command) {
                return (stale, Some((cycle, e)));
            }
        }
        (stale, None)
    }

    #[test]
    fn a_probe_timed_cycle_follows_the_probes_clock_without_sync() {
        // 300 ppm slow, within the 1000 ppm tolerance.
        let mut hal = probe_hal(DeviceFaults::default(), 300.0);
        assert!(hal.device_paced());
        assert_eq!(run_probe_timed(&mut hal, 1_000), (0, None));
        let started = hal.io().expect("open").now_ns();
        assert_eq!(run_probe_timed(&mut hal, 2_000), (0, None));
        let elapsed = hal.io().expect("open").now_ns() - started;
        let stats = hal.stats();
        assert_eq!(stats.syncs_sent, 0, "no SYNC in a probe-timed cycle");
        assert_eq!(stats.tpdos_accepted, 3_000);
        assert_eq!(stats.probe_missed_cycles, 0);
        assert!(
            (stats.probe_drift_ppm - 300.0).abs() < 5.0,
            "measured {} ppm",
            stats.probe_drift_ppm
        );
        // The loop ran at the probe's period, not its own.
        let period = elapsed as f64 / 2_000.0;
        assert!(
            (period / TICK_NS as f64 - 1.0 - 300e-6).abs() < 5e-6,
            "{period} ns per cycle"
        );
        let device = hal.io().expect("open").device();
        let report = device.lock().expect("not poisoned").report();
        assert_eq!(report.syncs, 0);
        assert_eq!(report.rpdo_counter_errors, 0);
        assert_eq!(report.ticks_without_new_rpdo, 0, "an RPDO every period");
    }

    #[test]
    fn a_probe_clock_beyond_the_drift_tolerance_is_a_fault() {
        let mut hal = probe_hal(DeviceFaults::default(), 3_000.0);
        let (_, fault) = run_probe_timed(&mut hal, 3_000);
        let (cycle, e) = fault.expect("a drift fault");
        let HalError::ProbeClockDrift {
            drift_ppm,
            tolerance_ppm,
        } = e
        else {
            panic!("drift, got {e:?}")
        };
        assert_eq!(tolerance_ppm, 1000);
        // Measured between the lock's times, which lag a steady drift d per period by d / 0.1
        // (LATE_PHASE_GAIN): over the 512-period window that reads about 2 % low.
        assert!((2_900..=3_050).contains(&drift_ppm), "{drift_ppm} ppm");
        // Measured over the first full window.
        assert_eq!(
            u64::from(cycle),
            super::super::config::PROBE_DRIFT_WINDOW_CYCLES
        );
        // Fast as well as slow.
        let mut hal = probe_hal(DeviceFaults::default(), -3_000.0);
        let (_, fault) = run_probe_timed(&mut hal, 3_000);
        assert!(
            matches!(fault, Some((_, HalError::ProbeClockDrift { drift_ppm, .. })) if drift_ppm < -2_900),
            "{fault:?}"
        );
    }

    #[test]
    fn a_stopped_probe_clock_is_missed_cycles_then_lost() {
        let mut hal = probe_hal(
            DeviceFaults {
                probe_clock_stop_after: Some(100),
                ..DeviceFaults::default()
            },
            0.0,
        );
        let (stale, fault) = run_probe_timed(&mut hal, 1_000);
        let lost = CanConfig::default().probe_lost_cycles;
        assert_eq!(
            fault,
            Some((100 + lost - 1, HalError::ProbeClockLost { missed: lost }))
        );
        assert_eq!(
            stale,
            lost - 1,
            "the missed cycles before the loss are stale"
        );
        assert_eq!(hal.stats().probe_missed_cycles, u64::from(lost));
    }

    #[test]
    fn a_duplicated_tpdo_is_a_fault() {
        let mut hal = probe_hal(
            DeviceFaults {
                duplicate_tpdo_after: Some(40),
                ..DeviceFaults::default()
            },
            0.0,
        );
        let (_, fault) = run_probe_timed(&mut hal, 1_000);
        // The copy is queued right behind the original: the read that takes sample 40 also
        // handles what is queued behind it (`take_newest_queued`), so cycle 40 latches.
        assert_eq!(
            fault,
            Some((40, HalError::TpdoDuplicate { counter: 40 % 16 }))
        );
    }

    #[test]
    fn an_early_tpdo_is_a_fault() {
        let mut hal = probe_hal(
            DeviceFaults {
                early_tpdo_after: Some(40),
                ..DeviceFaults::default()
            },
            0.0,
        );
        let (_, fault) = run_probe_timed(&mut hal, 1_000);
        let Some((cycle, HalError::TpdoEarly { counter, early_us })) = fault else {
            panic!("an early TPDO, got {fault:?}")
        };
        assert_eq!((cycle, counter), (41, 41 % 16));
        // Half a period early: 178.6 us.
        assert!((170..=180).contains(&early_us), "{early_us} us");
    }

    #[test]
    fn a_clean_bus_runs_in_lockstep() {
        let mut hal = hal_over_bus(DeviceFaults::default());
        assert_eq!(
            run_until_error(&mut hal, 3_000),
            None,
            "no fault on a clean bus"
        );
        let device = hal.io().expect("open").device();
        let report = device.lock().expect("not poisoned").report();
        assert_eq!(report.syncs, 3_000);
        assert_eq!(
            report.plant_steps, 2_999,
            "one tick per SYNC after the first"
        );
        assert_eq!(
            report.ticks_without_new_rpdo, 0,
            "an RPDO before every SYNC"
        );
        assert_eq!(report.rpdo_counter_errors, 0);
        assert_eq!(report.rpdos_enabled, 3_000);
        let stats = hal.stats();
        assert_eq!(stats.tpdos_accepted, 3_000);
        assert!(
            stats.heartbeats >= 2 * 10,
            "heartbeats every 100 ms of 1.07 s: {}",
            stats.heartbeats
        );
    }

    #[test]
    fn a_silent_node_is_a_probe_timeout_after_exactly_the_timeout() {
        let mut hal = hal_over_bus(DeviceFaults {
            silent_after: Some(50),
            ..DeviceFaults::default()
        });
        let (cycle, call, e) = run_until_error(&mut hal, 1_000).expect("a fault");
        assert_eq!((cycle, call), (50, "read"));
        assert_eq!(
            e,
            HalError::ProbeTimeout {
                waited_us: CanConfig::default().tpdo_timeout_us
            }
        );
    }

    #[test]
    fn a_lost_heartbeat_is_heartbeat_lost_for_that_node() {
        let mut hal = hal_over_bus(DeviceFaults {
            heartbeat_loss_after: Some(10),
            ..DeviceFaults::default()
        });
        let (_, call, e) = run_until_error(&mut hal, 10_000).expect("a fault");
        assert_eq!(call, "read");
        let HalError::HeartbeatLost { node_id, silent_ms } = e else {
            panic!("heartbeat loss, got {e:?}")
        };
        assert_eq!(node_id, 0x20);
        // Lost once silent longer than the timeout (300 ms + part of a tick, printed in whole ms).
        assert!(
            silent_ms >= CanConfig::default().heartbeat_timeout_ms,
            "{silent_ms} ms"
        );
    }

    #[test]
    fn a_stale_counter_is_a_counter_fault() {
        let mut hal = hal_over_bus(DeviceFaults {
            stale_counter_after: Some(20),
            ..DeviceFaults::default()
        });
        let (cycle, _, e) = run_until_error(&mut hal, 100).expect("a fault");
        assert_eq!(cycle, 20);
        assert_eq!(
            e,
            HalError::Counter {
                expected: 4,
                got: 3
            },
            "TPDO 19 had counter 3"
        );
    }

    #[test]
    fn bus_off_is_a_bus_fault_and_an_emcy_when_error_frames_are_refused() {
        let faults = DeviceFaults {
            bus_off_after: Some(5),
            ..DeviceFaults::default()
        };
        let mut hal = hal_over_bus(faults);
        let (_, _, e) = run_until_error(&mut hal, 100).expect("a fault");
        assert_eq!(e, HalError::Bus(BusFault::BusOff));
        let mut hal = hal_with(faults, EmulatedBus::refuse_error_frames);
        let (_, _, e) = run_until_error(&mut hal, 100).expect("a fault");
        assert_eq!(
            e,
            HalError::Emergency {
                node_id: 0x20,
                code: 0x8100,
                register: 0x11
            }
        );
    }

    #[test]
    fn an_emcy_is_an_emergency() {
        let mut hal = hal_over_bus(DeviceFaults {
            emcy_after: Some(7),
            ..DeviceFaults::default()
        });
        let (_, _, e) = run_until_error(&mut hal, 100).expect("a fault");
        assert_eq!(
            e,
            HalError::Emergency {
                node_id: 0x20,
                code: 0x2310,
                register: 0x03
            }
        );
    }

    #[test]
    fn a_full_transmit_queue_is_tx_queue_full_and_never_blocks() {
        let mut hal = hal_over_bus(DeviceFaults {
            block_transmit_after: Some(9),
            ..DeviceFaults::default()
        });
        let (cycle, call, e) = run_until_error(&mut hal, 100).expect("a fault");
        assert_eq!((cycle, call, e), (9, "write", HalError::TxQueueFull));
        assert_eq!(
            hal.safe_stop(),
            Err(HalError::TxQueueFull),
            "safe_stop reports it too, without waiting"
        );
    }

    #[test]
    fn a_spoofed_tpdo_before_the_real_one_is_caught_at_the_next_cycle() {
        let mut hal = hal_over_bus(DeviceFaults {
            spoof_tpdo_after: Some(30),
            ..DeviceFaults::default()
        });
        let (cycle, call, e) = run_until_error(&mut hal, 100).expect("a fault");
        // The spoof (counter 30 mod 16) was taken at cycle 30; the real answer, which came
        // after it, is outside any window.
        assert_eq!((cycle, call), (31, "read"));
        assert_eq!(e, HalError::TpdoOutsideWindow { counter: 14 });
        assert_eq!(hal.stats().tpdos_outside_window, 1);
    }

    #[test]
    fn a_second_sync_source_is_another_master() {
        let mut hal = hal_over_bus(DeviceFaults {
            foreign_sync_after: Some(30),
            ..DeviceFaults::default()
        });
        let (cycle, call, e) = run_until_error(&mut hal, 100).expect("a fault");
        assert_eq!((cycle, call), (31, "read"));
        assert_eq!(
            e,
            HalError::ForeignMaster {
                frame: crate::MasterFrame::Sync,
                id: 0x080
            }
        );
    }

    #[test]
    fn another_masters_rpdo_is_a_fault_and_the_amplifier_drops_it() {
        let config = CanConfig::default();
        let mut hal = hal_over_bus(DeviceFaults::default());
        assert_eq!(run_until_error(&mut hal, 40), None);
        // A second daemon's first command: its own counter (0), enabled.
        let other = CanSession::new(&config).expect("valid");
        let frame = other
            .rpdo_frame(&Command {
                force_n: [5.24, 10.0],
                enable: true,
            })
            .expect("valid");
        let bus = hal.io_mut().expect("open");
        bus.inject(frame);
        let device = bus.device();
        let (cycle, call, e) = run_until_error(&mut hal, 10).expect("a fault");
        assert_eq!((cycle, call), (0, "read"));
        assert_eq!(
            e,
            HalError::ForeignMaster {
                frame: crate::MasterFrame::Rpdo,
                id: 0x220
            }
        );
        let report = device.lock().expect("not poisoned").report();
        assert_eq!(report.rpdo_counter_errors, 1, "counter 0 after 40");
        assert!(!report.last_command_enabled, "not applied");
        assert_eq!(report.last_command_force_N, [0.0, 0.0]);
    }

    #[test]
    fn a_third_party_nmt_reset_of_the_amplifier_is_a_fault_and_zero_force() {
        let mut hal = hal_over_bus(DeviceFaults {
            nmt_reset_amplifier_after: Some(30),
            ..DeviceFaults::default()
        });
        let (cycle, call, e) = run_until_error(&mut hal, 100).expect("a fault");
        assert_eq!((cycle, call), (31, "read"));
        assert_eq!(
            e,
            HalError::ForeignMaster {
                frame: crate::MasterFrame::Nmt,
                id: 0x000
            }
        );
        let _ = hal.safe_stop();
        let device = hal.io().expect("open").device();
        let device = device.lock().expect("not poisoned");
        assert_eq!(device.state(Node::Amplifier), NmtState::PreOperational);
        let report = device.report();
        assert!(!report.last_command_enabled, "the held command is gone");
        assert_eq!(report.last_command_force_N, [0.0, 0.0]);
    }

    #[test]
    fn activation_beside_another_master_is_refused() {
        let config = CanConfig::default();
        let device =
            DeviceEmulator::new(&config, still_plant_spec(), DeviceFaults::default(), false)
                .expect("valid");
        let session = CanSession::new(&config).expect("valid");
        let mut bus = EmulatedBus::new(
            device,
            &config,
            Some(&session.receive_ids()),
            BusTiming::of(&config, TICK_NS),
        );
        // The running master's SYNC, already on the bus when this one starts.
        bus.inject(session.sync_frame());
        let mut hal = SocketCanHal::with_io(&config, bus).expect("valid");
        hal.configure().expect("configure");
        assert_eq!(
            hal.activate(),
            Err(HalError::ForeignMaster {
                frame: crate::MasterFrame::Sync,
                id: 0x080
            })
        );
        let device = hal.io().expect("open").device();
        let device = device.lock().expect("not poisoned");
        assert_eq!(
            device.state(Node::Amplifier),
            NmtState::PreOperational,
            "no NMT start was sent"
        );
    }

    #[test]
    fn a_blocked_daemon_leaves_the_amplifier_at_zero_after_its_rpdo_timeout() {
        let mut hal = hal_over_bus(DeviceFaults {
            block_transmit_after: Some(9),
            ..DeviceFaults::default()
        });
        assert!(run_until_error(&mut hal, 100).is_some());
        let bus = hal.io_mut().expect("open");
        let device = bus.device();
        // Nothing of the daemon's gets out; let 3 ms pass on the bus.
        let until = bus.now_ns() + 3_000_000;
        while bus.now_ns() < until {
            while bus.try_recv().expect("in memory").is_some() {}
            bus.wait_until(until).expect("in memory");
        }
        let report = device.lock().expect("not poisoned").report();
        assert_eq!(report.rpdo_timeouts, 1);
        assert!(!report.last_command_enabled);
        assert_eq!(report.last_command_force_N, [0.0, 0.0]);
    }

    #[test]
    fn a_pause_between_activation_and_the_loop_is_no_rpdo_timeout() {
        let mut hal = hal_over_bus(DeviceFaults::default());
        // The real-time set-up (thread, mlockall, prefaulting) after activate's disabled RPDO:
        // longer than the amplifier's RPDO timeout.
        let bus = hal.io_mut().expect("open");
        let until = bus.now_ns() + 5_000_000;
        while bus.now_ns() < until {
            while bus.try_recv().expect("in memory").is_some() {}
            bus.wait_until(until).expect("in memory");
        }
        assert_eq!(run_until_error(&mut hal, 100), None);
        let device = hal.io().expect("open").device();
        assert_eq!(
            device.lock().expect("not poisoned").report().rpdo_timeouts,
            0
        );
    }

    #[test]
    fn activation_needs_both_heartbeats() {
        let config = CanConfig::default();
        let device =
            DeviceEmulator::new(&config, still_plant_spec(), DeviceFaults::default(), false)
                .expect("valid");
        // Filters that pass only the TPDO: the heartbeats never reach the backend.
        let session = CanSession::new(&config).expect("valid");
        let ids = [session.codec().cob_id(MessageKind::Tpdo)];
        let bus = EmulatedBus::new(device, &config, Some(&ids), BusTiming::of(&config, TICK_NS));
        let mut hal = SocketCanHal::with_io(&config, bus).expect("valid");
        hal.configure().expect("configure");
        let Err(HalError::Setup(text)) = hal.activate() else {
            panic!("activation must fail")
        };
        assert!(
            text.contains("no heartbeat from the probe node 0x10"),
            "{text}"
        );
        assert!(text.contains("\"can0\""), "names the interface: {text}");
    }

    #[test]
    fn lifecycle_is_enforced_and_safe_stop_is_idempotent() {
        let config = CanConfig::default();
        let mut hal = SocketCanHal::new(&config).expect("valid");
        let mut reading = Reading::default();
        assert!(matches!(
            hal.read(&mut reading),
            Err(HalError::Lifecycle { call: "read", .. })
        ));
        assert_eq!(hal.safe_stop(), Ok(()), "nothing open, nothing to stop");
        let mut hal = hal_over_bus(DeviceFaults::default());
        assert_eq!(hal.safe_stop(), Ok(()));
        assert_eq!(hal.safe_stop(), Ok(()));
        hal.deactivate().expect("deactivate");
        assert!(
            matches!(hal.configure(), Err(HalError::Setup(_))),
            "a given I/O cannot be reopened"
        );
    }

    #[test]
    fn deactivation_stops_the_nodes_with_a_safe_command_first() {
        let mut hal = hal_over_bus(DeviceFaults::default());
        run_until_error(&mut hal, 10);
        let device = hal.io().expect("open").device();
        hal.deactivate().expect("deactivate");
        let device = device.lock().expect("not poisoned");
        assert_eq!(device.state(Node::Probe), NmtState::Stopped);
        assert_eq!(device.state(Node::Amplifier), NmtState::Stopped);
        let report = device.report();
        assert!(!report.last_command_enabled);
        assert_eq!(report.last_command_force_N, [0.0, 0.0]);
    }
}

//! [`DeviceEmulator`]: the probe node and the amplifier node of the CAN protocol, played over
//! the simulated lathe plant, as a state machine without sockets (the `lathe-avc can-device`
//! command moves its frames).
//!
//! **Time.** The plant's clock advances exactly one control tick per SYNC: on SYNC k (k >= 1)
//! the plant runs from the previous SYNC to this one, then the probe samples and answers with
//! its TPDO. Within a tick, a command acts when a real amplifier would apply it
//! (`can.amplifier_apply`), plus its processing time (`can.amplifier_processing_us`):
//!
//! - **`sync`** (cyclic synchronous, as CiA 402 drives): the amplifier latches the last RPDO
//!   received before SYNC k+1 and applies it at that SYNC; the command computed from sample k
//!   acts one period (plus processing) after its sample, whatever the wall clock does, so a
//!   run over a bus in a software-emulated machine is as deterministic as the simulated
//!   backend with the same delay;
//! - **`arrival`**: the amplifier applies an RPDO when it arrives; its instant within the tick
//!   is the RPDO's arrival time after the SYNC's, on the clock the frames are handed over
//!   with (the wall clock of `can-device`, or the simulated clock of
//!   [`super::EmulatedBus`], which adds each frame's time on the wire).
//!
//! Either way the emulator measures each command's sample-to-actuation delay, in plant time
//! and on the clock ([`DeviceReport::actuation_delay_us`]).
//!
//! **Nodes.** They follow "What a device must do" in `PROTOCOL.md`: both boot (boot-up
//! heartbeat 0x00), go pre-operational, send heartbeats every `heartbeat_period_ms`, and
//! follow NMT commands addressed to them or to all (0); after an NMT command a node sends a
//! heartbeat at once. Only an operational probe answers SYNC, with one TPDO whose counter is 0
//! after each NMT start; only an operational amplifier takes RPDOs, and it drives the
//! actuator only when the latest RPDO has its enable bit set (else zero force). The amplifier
//! takes the first RPDO counter after an NMT start as is; after that a stale or skipped
//! counter is an error: that RPDO acts as zero force and the amplifier sends EMCY
//! [`RPDO_COUNTER_EMCY`]. Holding an enabled command, with no RPDO for
//! `amplifier_rpdo_timeout_us`, the amplifier drops it (zero force) and sends EMCY
//! [`RPDO_TIMEOUT_EMCY`]. Leaving operational (NMT
//! stop, pre-operational, reset) drops the command too: zero force at once, and it resumes
//! only with a new RPDO after the next NMT start.
//!
//! **Faults** ([`DeviceFaults`], each after N SYNCs answered): fall silent (no TPDO, no
//! heartbeat, no NMT answer); repeat the TPDO counter (stale data); stop the amplifier's
//! heartbeat; send an amplifier EMCY; go bus off (an error frame with the bus-off class,
//! then silent); block the daemon's transmit queue after answering (an action for the
//! command: a qdisc that drops every frame on the daemon's interface, so its next write
//! fails with ENOBUFS) and carry on normally; set the TPDO's sensor-fault bit. Three play a
//! third node on the bus instead (its frames go to the daemon; the emulator's own nodes do
//! not hear them, as a node does not receive what it sends): a spoofed TPDO just before the
//! real one; a second SYNC source; a third party's NMT reset of the amplifier (the amplifier,
//! on the same bus, does hear that one and reboots).

use serde::Serialize;

use super::RawFrame;
use super::bus_load::CycleMode;
use super::codec::{
    Codec, CounterCheck, CounterProducer, CounterSequence, Emcy, ForceCommand, Message, NmtCommand,
    NmtState, Node, ProbeSample, ProbeStatus,
};
use super::config::{AmplifierApply, CanConfig, ConfigErrors};
use super::io::ErrorFrame;
use crate::AXES;
use crate::sim::{SimPlant, SimPlantSpec};

/// The EMCY the amplifier sends for [`DeviceFaults::emcy_after`]: 0x2310, continuous output
/// over-current (CiA 301 class "current, device output side"), error register: generic +
/// current.
pub const AMPLIFIER_EMCY: Emcy = Emcy {
    error_code: 0x2310,
    error_register: 0x03,
    manufacturer: [0; 5],
};

/// The EMCY the amplifier sends when its RPDO timeout expires: 0x8250, RPDO timeout (CiA
/// 301), error register: generic + communication.
pub const RPDO_TIMEOUT_EMCY: Emcy = Emcy {
    error_code: 0x8250,
    error_register: 0x11,
    manufacturer: [0; 5],
};

/// The EMCY the amplifier sends for an RPDO counter error: 0x8200, protocol error (CiA 301),
/// error register: generic + communication; manufacturer byte 0 is 0x01 (RPDO counter), bytes
/// 1 and 2 the counter expected and the one received.
pub const RPDO_COUNTER_EMCY: Emcy = Emcy {
    error_code: 0x8200,
    error_register: 0x11,
    manufacturer: [0x01, 0, 0, 0, 0],
};

/// How far the spoofed TPDO of [`DeviceFaults::spoof_tpdo_after`] moves the radial reading, m.
pub const SPOOF_OFFSET_M: f64 = 20e-6;

/// The EMCY sent when an error frame cannot be sent for a simulated bus off: 0x8100,
/// communication error (generic).
pub const BUS_OFF_FALLBACK_EMCY: Emcy = Emcy {
    error_code: 0x8100,
    error_register: 0x11,
    manufacturer: [0; 5],
};

/// The error frame of a controller going bus off (`CAN_ERR_BUSOFF`, with the controller
/// problem "tx passive" and error counters at the bus-off threshold, as a driver reports it).
pub const BUS_OFF_ERROR_FRAME: ErrorFrame = ErrorFrame {
    class: libc::CAN_ERR_BUSOFF | libc::CAN_ERR_CRTL | libc::CAN_ERR_CNT,
    data: [0, libc::CAN_ERR_CRTL_TX_PASSIVE as u8, 0, 0, 0, 0, 255, 0],
};

/// Faults to show, each from the SYNC after the N-th one answered (`None`: never).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct DeviceFaults {
    /// Both nodes stop sending anything (TPDO, heartbeat) and stop answering.
    pub silent_after: Option<u64>,
    /// The probe repeats the counter of its last TPDO (fresh values, stale counter).
    pub stale_counter_after: Option<u64>,
    /// Bus off: an error frame with the bus-off class, then silent.
    pub bus_off_after: Option<u64>,
    /// The amplifier sends [`AMPLIFIER_EMCY`] once and carries on.
    pub emcy_after: Option<u64>,
    /// The amplifier's heartbeat stops; PDOs go on.
    pub heartbeat_loss_after: Option<u64>,
    /// The daemon's transmit queue is blocked ([`DeviceAction::BlockTransmitQueue`]) after
    /// this SYNC's TPDO went out; the nodes carry on.
    pub block_transmit_after: Option<u64>,
    /// The probe sets its sensor-fault bit (both values invalid) in every TPDO.
    pub sensor_fault_after: Option<u64>,
    /// A third node sends one spoofed TPDO (the next counter, the radial reading
    /// [`SPOOF_OFFSET_M`] off) just before the probe's real answer.
    pub spoof_tpdo_after: Option<u64>,
    /// A third node sends a SYNC of its own after every SYNC answered: a second SYNC source.
    pub foreign_sync_after: Option<u64>,
    /// A third node sends NMT reset node to the amplifier, once; the amplifier reboots.
    pub nmt_reset_amplifier_after: Option<u64>,
    /// Probe-timed cycle: after sample N the probe's clock stops (no more TPDOs; the
    /// heartbeats go on).
    pub probe_clock_stop_after: Option<u64>,
    /// Probe-timed cycle: sample N's TPDO goes out twice.
    pub duplicate_tpdo_after: Option<u64>,
    /// Probe-timed cycle: the sample after N comes half a period early.
    pub early_tpdo_after: Option<u64>,
}

/// What the emulator wants done.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DeviceAction {
    /// Send this frame.
    Send(RawFrame),
    /// Send this error frame (a simulated bus fault); if that is impossible, tell the
    /// emulator with [`DeviceEmulator::error_frame_refused`].
    SendError(ErrorFrame),
    /// Make the daemon's interface drop every frame it sends from now on (its transmit queue
    /// is full); the emulator's own frames must still get through.
    BlockTransmitQueue,
}

/// What the emulator saw and did, for `can-device --summary`.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
#[allow(non_snake_case)]
pub struct DeviceReport {
    /// SYNC frames received (answered or not).
    pub syncs: u64,
    /// Plant ticks advanced (one per SYNC after the first, until silent).
    pub plant_steps: u64,
    /// TPDOs sent.
    pub tpdos_sent: u64,
    /// RPDOs the amplifier took.
    pub rpdos_received: u64,
    /// Of those, with the enable bit set.
    pub rpdos_enabled: u64,
    /// RPDOs whose counter did not follow the previous one (each acted as zero force and
    /// was answered with EMCY 0x8200).
    pub rpdo_counter_errors: u64,
    /// Times the amplifier's RPDO timeout expired (zero force, EMCY 0x8250).
    pub rpdo_timeouts: u64,
    /// EMCY frames sent.
    pub emcys_sent: u64,
    /// Ticks advanced without a new RPDO since the previous SYNC (the last command held).
    pub ticks_without_new_rpdo: u64,
    /// NMT commands received.
    pub nmt_commands: u64,
    /// Frames that were not for these nodes or did not decode.
    pub ignored_frames: u64,
    /// The command the amplifier holds: force per axis, N (the last RPDO taken; zero after an
    /// RPDO timeout, a counter error, or leaving operational).
    pub last_command_force_N: [f64; AXES],
    /// The command the amplifier holds: enable bit.
    pub last_command_enabled: bool,
    /// The force the amplifier drives: zero when it is not operational or holds a disabled
    /// command, else the actuators' force at the end of the last tick advanced, per axis, N.
    pub output_force_N: [f64; AXES],
    /// RMS of the true tool displacement over the ticks advanced, per axis, m.
    pub truth_rms_m: [f64; AXES],
    /// RMS about its mean (the dynamic part), per axis, m.
    pub truth_dynamic_rms_m: [f64; AXES],
    /// The fault shown, and at which SYNC (0-based) it started.
    pub fault: Option<(&'static str, u64)>,
    /// How the amplifier applied commands: "sync" or "arrival".
    pub amplifier_apply: &'static str,
    /// Sample-to-actuation delay of the commands applied, in plant time, us.
    pub actuation_delay_us: DelayStats,
    /// The same on the clock the frames came with (the wall clock in `can-device`), us.
    pub actuation_delay_clock_us: DelayStats,
    /// How a bus off was signalled: "error frame" or "EMCY (error frame refused)".
    pub bus_off_signalled_by: Option<&'static str>,
    /// What started a cycle: "sync" or "probe" (the probe's own clock).
    pub cycle: &'static str,
    /// Probe-timed cycle: samples the probe took on its own clock.
    pub probe_samples: u64,
    /// Probe-timed cycle: the drift of the probe's clock against the loop period, ppm.
    pub probe_drift_ppm: f64,
    /// Wire time added to each command's arrival (a virtual interface has none), us.
    pub added_wire_time_us: f64,
    /// Probe-timed cycle: times the emulator fell more than a period behind its probe clock (its
    /// process stalled) and sent the samples it owed at once, late.
    pub probe_clock_stalls: u64,
}

/// Smallest, mean and largest of a series of delays, us.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DelayStats {
    /// Values recorded.
    pub count: u64,
    /// Smallest, us.
    pub min: f64,
    /// Mean, us.
    pub mean: f64,
    /// Largest, us.
    pub max: f64,
}

impl Default for DelayStats {
    fn default() -> Self {
        Self {
            count: 0,
            min: f64::NAN,
            mean: f64::NAN,
            max: f64::NAN,
        }
    }
}

impl DelayStats {
    fn push(&mut self, us: f64) {
        if self.count == 0 {
            (self.min, self.mean, self.max) = (us, 0.0, us);
        }
        self.count += 1;
        self.min = self.min.min(us);
        self.max = self.max.max(us);
        self.mean += (us - self.mean) / self.count as f64;
    }
}

/// Running mean and variance (Welford), per axis.
#[derive(Debug, Clone, Copy, Default)]
struct RunningStats {
    n: u64,
    mean: [f64; AXES],
    m2: [f64; AXES],
    sum_sq: [f64; AXES],
}

impl RunningStats {
    fn push(&mut self, x: [f64; AXES]) {
        self.n += 1;
        let n = self.n as f64;
        for (i, &xi) in x.iter().enumerate() {
            let delta = xi - self.mean[i];
            self.mean[i] += delta / n;
            self.m2[i] += delta * (xi - self.mean[i]);
            self.sum_sq[i] += xi * xi;
        }
    }

    fn rms(&self) -> [f64; AXES] {
        let n = self.n.max(1) as f64;
        self.sum_sq.map(|s| (s / n).sqrt())
    }

    fn dynamic_rms(&self) -> [f64; AXES] {
        let n = self.n.max(1) as f64;
        self.m2.map(|m| (m / n).sqrt())
    }
}

/// The two nodes over the plant. See the module documentation.
#[derive(Debug)]
pub struct DeviceEmulator {
    codec: Codec,
    plant: SimPlant,
    faults: DeviceFaults,
    states: [NmtState; 2],
    tpdo_counter: CounterProducer,
    last_tpdo_counter: Option<u8>,
    stale_counter: Option<u8>,
    rpdo_check: CounterCheck,
    command: ForceCommand,
    new_command: bool,
    /// When the amplifier last took an enabled RPDO (its RPDO timeout runs from there); `None`
    /// while it holds a disabled command, and after a timeout.
    last_rpdo_ns: Option<u64>,
    rpdo_timeout_ns: u64,
    apply: AmplifierApply,
    processing_s: f64,
    /// Added to each command's arrival in `arrival` mode: the frames' time on a real wire,
    /// which a virtual interface does not take (see [`DeviceEmulator::add_wire_time`]), s.
    added_wire_s: f64,
    /// The clock time of the latest SYNC, and the plant time of its sample.
    last_sync: Option<(u64, f64)>,
    silent: bool,
    sensor_fault: bool,
    amplifier_heartbeat_stopped: bool,
    heartbeat_period_ns: u64,
    next_heartbeat_ns: u64,
    stats: RunningStats,
    trace: Option<Vec<[f64; AXES]>>,
    report: DeviceReport,
    /// `can.cycle`: whether the probe samples on SYNC or on its own clock.
    cycle: CycleMode,
    /// Probe-timed cycle: the probe's sampling period (the loop's, drifted), ns.
    sample_period_ns: Option<f64>,
    /// Probe-timed cycle: when the probe samples next (armed while it is operational).
    next_sample_ns: Option<f64>,
    probe_clock_stopped: bool,
}

impl DeviceEmulator {
    /// The nodes of `config` over a plant built from `plant`, showing `faults`. With
    /// `record_trace`, every tick's true displacement is kept ([`DeviceEmulator::trace`]).
    pub fn new(
        config: &CanConfig,
        plant: SimPlantSpec,
        faults: DeviceFaults,
        record_trace: bool,
    ) -> Result<Self, ConfigErrors> {
        Ok(DeviceEmulator {
            codec: Codec::new(config)?,
            plant: SimPlant::new(plant),
            faults,
            states: [NmtState::BootUp; 2],
            tpdo_counter: CounterProducer::new(CounterSequence::PDO),
            last_tpdo_counter: None,
            stale_counter: None,
            rpdo_check: CounterCheck::new(CounterSequence::PDO),
            command: ForceCommand {
                force_n: [0.0; AXES],
                enable: false,
                counter: 0,
            },
            new_command: false,
            last_rpdo_ns: None,
            rpdo_timeout_ns: u64::from(config.amplifier_rpdo_timeout_us.max(1)) * 1_000,
            apply: config.amplifier_apply,
            processing_s: f64::from(config.amplifier_processing_us) * 1e-6,
            added_wire_s: 0.0,
            last_sync: None,
            silent: false,
            sensor_fault: false,
            amplifier_heartbeat_stopped: false,
            heartbeat_period_ns: u64::from(config.heartbeat_period_ms.max(1)) * 1_000_000,
            next_heartbeat_ns: 0,
            stats: RunningStats::default(),
            trace: record_trace.then(Vec::new),
            report: DeviceReport {
                amplifier_apply: match config.amplifier_apply {
                    AmplifierApply::Sync => "sync",
                    AmplifierApply::Arrival => "arrival",
                },
                cycle: config.cycle.as_str(),
                ..DeviceReport::default()
            },
            cycle: config.cycle,
            sample_period_ns: None,
            next_sample_ns: None,
            probe_clock_stopped: false,
        })
    }

    /// Probe-timed cycle: the probe samples every `period_ns` (the loop period) off by
    /// `drift_ppm` on its own clock: its period is `period_ns x (1 + drift_ppm 1e-6)`.
    pub fn set_probe_clock(&mut self, period_ns: u64, drift_ppm: f64) {
        let period = period_ns as f64 * (1.0 + drift_ppm * 1e-6);
        self.sample_period_ns = (period.is_finite() && period >= 1.0).then_some(period);
        self.report.probe_drift_ppm = drift_ppm;
    }

    /// On a virtual interface (vcan, vxcan) a frame arrives the moment it is sent; a real bus
    /// takes its bits' time. With this, a command in `arrival` mode acts `wire_s` later than it
    /// arrived: pass the TPDO's and the RPDO's worst-case wire time, and the emulator is as
    /// late as the real bus (the TPDO's share: the daemon would have heard the sample later).
    pub fn add_wire_time(&mut self, wire_s: f64) {
        self.added_wire_s = if wire_s.is_finite() {
            wire_s.max(0.0)
        } else {
            0.0
        };
        self.report.added_wire_time_us = self.added_wire_s * 1e6;
    }

    /// Whether the probe's sampling clock is set (probe-timed cycle).
    pub fn has_probe_clock(&self) -> bool {
        self.sample_period_ns.is_some()
    }

    /// Probe-timed cycle: the probe samples when its clock says so (and arms its clock when
    /// it became operational).
    fn run_probe_clock(&mut self, now_ns: u64, out: &mut Vec<DeviceAction>) {
        let Some(period) = self.sample_period_ns else {
            return;
        };
        if self.cycle != CycleMode::Probe
            || self.silent
            || self.probe_clock_stopped
            || self.state(Node::Probe) != NmtState::Operational
        {
            self.next_sample_ns = None;
            return;
        }
        let Some(mut due) = self.next_sample_ns else {
            self.next_sample_ns = Some(now_ns as f64 + period);
            return;
        };
        if due + period < now_ns as f64 {
            // Behind by more than a period (the emulator's process stalled): the samples it
            // missed go out now, late, as a real probe's frames would after a blocked bus.
            // Its clock keeps its phase: a probe's clock does not jump because its frames
            // were late.
            self.report.probe_clock_stalls += 1;
        }
        while due <= now_ns as f64 && !self.probe_clock_stopped && !self.silent {
            let k = self.report.probe_samples;
            self.report.probe_samples += 1;
            self.sample(k, due as u64, out);
            due += if self.faults.early_tpdo_after == Some(k) {
                self.mark("the next TPDO half a period early", k);
                0.5 * period
            } else {
                period
            };
        }
        self.next_sample_ns = Some(due);
    }

    /// The plant (tests).
    pub fn plant(&self) -> &SimPlant {
        &self.plant
    }

    /// The report so far.
    pub fn report(&self) -> DeviceReport {
        let mut report = self.report.clone();
        report.plant_steps = self.stats.n;
        report.truth_rms_m = self.stats.rms();
        report.truth_dynamic_rms_m = self.stats.dynamic_rms();
        report.last_command_force_N = self.command.force_n;
        report.last_command_enabled = self.command.enable;
        let driving = self.state(Node::Amplifier) == NmtState::Operational && self.command.enable;
        report.output_force_N = if driving {
            self.plant.actuator_force_n()
        } else {
            [0.0; AXES]
        };
        report
    }

    /// The true displacement of every tick advanced, per axis, m (when recorded).
    pub fn trace(&self) -> Option<&[[f64; AXES]]> {
        self.trace.as_deref()
    }

    /// The NMT state of a node.
    pub fn state(&self, node: Node) -> NmtState {
        self.states[node as usize]
    }

    /// When the emulator next needs the time (a heartbeat, the amplifier's RPDO timeout), on the
    /// clock of [`DeviceEmulator::on_time`].
    pub fn next_deadline_ns(&self) -> u64 {
        let beat_or_rpdo = match self.rpdo_deadline_ns() {
            Some(t) => t.min(self.next_heartbeat_ns),
            None => self.next_heartbeat_ns,
        };
        match self.next_sample_ns {
            Some(t) if self.cycle == CycleMode::Probe => beat_or_rpdo.min(t.ceil() as u64),
            _ => beat_or_rpdo,
        }
    }

    /// When the amplifier's RPDO timeout expires, while it runs.
    fn rpdo_deadline_ns(&self) -> Option<u64> {
        if self.silent || self.state(Node::Amplifier) != NmtState::Operational {
            return None;
        }
        self.last_rpdo_ns
            .map(|t| t.saturating_add(self.rpdo_timeout_ns))
    }

    /// The amplifier's RPDO timeout, if it expired by `now_ns`: zero force from now, the
    /// command dropped, EMCY 0x8250, and the next RPDO's counter taken as is.
    fn check_rpdo_timeout(&mut self, now_ns: u64, out: &mut Vec<DeviceAction>) {
        if self
            .rpdo_deadline_ns()
            .is_none_or(|deadline| now_ns < deadline)
        {
            return;
        }
        self.last_rpdo_ns = None;
        self.rpdo_check.reset();
        self.report.rpdo_timeouts += 1;
        self.drop_command();
        self.emcy(&RPDO_TIMEOUT_EMCY, out);
    }

    /// The amplifier drops the command it holds: zero force from now (the start of the next
    /// tick of the plant), disabled.
    fn drop_command(&mut self) {
        self.command = ForceCommand {
            force_n: [0.0; AXES],
            enable: false,
            counter: self.command.counter,
        };
        self.new_command = false;
        let now_s = self.plant.time_s();
        self.plant.schedule_force(now_s, [0.0; AXES]);
    }

    fn emcy(&mut self, emcy: &Emcy, out: &mut Vec<DeviceAction>) {
        out.push(DeviceAction::Send(
            self.codec.encode_emcy(Node::Amplifier, emcy),
        ));
        self.report.emcys_sent += 1;
    }

    /// Power on at `now_ns`: both nodes send their boot-up message and go pre-operational.
    pub fn boot(&mut self, now_ns: u64, out: &mut Vec<DeviceAction>) {
        for node in [Node::Probe, Node::Amplifier] {
            self.set_state(node, NmtState::BootUp, out);
            self.states[node as usize] = NmtState::PreOperational;
        }
        self.next_heartbeat_ns = now_ns + self.heartbeat_period_ns;
    }

    /// What is due at `now_ns`: the amplifier's RPDO timeout, heartbeats.
    pub fn on_time(&mut self, now_ns: u64, out: &mut Vec<DeviceAction>) {
        if !self.silent {
            self.check_rpdo_timeout(now_ns, out);
        }
        self.run_probe_clock(now_ns, out);
        if now_ns < self.next_heartbeat_ns {
            return;
        }
        for node in [Node::Probe, Node::Amplifier] {
            self.heartbeat(node, out);
        }
        self.next_heartbeat_ns += self.heartbeat_period_ns;
        if self.next_heartbeat_ns <= now_ns {
            // Far behind (a stall): resume the period from now instead of a burst.
            self.next_heartbeat_ns = now_ns + self.heartbeat_period_ns;
        }
    }

    /// The error frame of [`DeviceAction::SendError`] could not be sent (the interface does
    /// not take error frames from user space): signal the bus off with an EMCY instead.
    pub fn error_frame_refused(&mut self, out: &mut Vec<DeviceAction>) {
        let frame = self
            .codec
            .encode_emcy(Node::Amplifier, &BUS_OFF_FALLBACK_EMCY);
        out.push(DeviceAction::Send(frame));
        self.report.bus_off_signalled_by = Some("EMCY (error frame refused)");
    }

    /// Handles one frame received at `now_ns` (the clock the caller keeps: CLOCK_MONOTONIC in
    /// `can-device`, the simulated clock of an [`super::EmulatedBus`]).
    pub fn on_frame(&mut self, frame: &RawFrame, now_ns: u64, out: &mut Vec<DeviceAction>) {
        if self.silent {
            return;
        }
        self.check_rpdo_timeout(now_ns, out);
        match self.codec.decode(frame) {
            Ok(Message::Sync { .. }) => self.on_sync(now_ns, out),
            Ok(Message::Rpdo(command)) => self.on_rpdo(command, now_ns, out),
            Ok(Message::Nmt {
                command,
                target_node_id,
            }) => self.on_nmt(command, target_node_id, out),
            // The daemon's side of the bus, or frames these nodes sent themselves.
            Ok(Message::Tpdo(_) | Message::Heartbeat { .. } | Message::Emcy { .. }) | Err(_) => {
                self.report.ignored_frames += 1;
            }
        }
    }

    fn heartbeat(&mut self, node: Node, out: &mut Vec<DeviceAction>) {
        if self.silent || (node == Node::Amplifier && self.amplifier_heartbeat_stopped) {
            return;
        }
        let state = self.states[node as usize];
        out.push(DeviceAction::Send(self.codec.encode_heartbeat(node, state)));
    }

    /// Sets a node's state and announces it with a heartbeat at once. The amplifier drops its
    /// command whenever it leaves operational.
    fn set_state(&mut self, node: Node, state: NmtState, out: &mut Vec<DeviceAction>) {
        let was = self.states[node as usize];
        self.states[node as usize] = state;
        if node == Node::Amplifier && was == NmtState::Operational && state != was {
            self.last_rpdo_ns = None;
            self.drop_command();
        }
        self.heartbeat(node, out);
    }

    fn on_nmt(&mut self, command: NmtCommand, target: u8, out: &mut Vec<DeviceAction>) {
        self.report.nmt_commands += 1;
        for node in [Node::Probe, Node::Amplifier] {
            if target != 0 && target != self.codec.node_id(node) {
                continue;
            }
            match command {
                NmtCommand::Start => {
                    // A (new) master's session starts: counters from the start.
                    match node {
                        Node::Probe => {
                            self.tpdo_counter = CounterProducer::new(CounterSequence::PDO)
                        }
                        Node::Amplifier => {
                            self.rpdo_check.reset();
                        }
                    }
                    self.set_state(node, NmtState::Operational, out)
                }
                NmtCommand::Stop => self.set_state(node, NmtState::Stopped, out),
                NmtCommand::EnterPreOperational => {
                    self.set_state(node, NmtState::PreOperational, out)
                }
                NmtCommand::ResetNode | NmtCommand::ResetCommunication => {
                    self.set_state(node, NmtState::BootUp, out);
                    self.states[node as usize] = NmtState::PreOperational;
                }
            }
        }
    }

    fn on_rpdo(&mut self, mut command: ForceCommand, now_ns: u64, out: &mut Vec<DeviceAction>) {
        if self.state(Node::Amplifier) != NmtState::Operational {
            self.report.ignored_frames += 1;
            return;
        }
        let expected = self.rpdo_check;
        if self.rpdo_check.check(command.counter).is_err() {
            // Not the daemon's clean sequence (lost frames, a repeat, another master): this
            // command is not applied; zero force instead, and say so.
            self.report.rpdo_counter_errors += 1;
            let mut emcy = RPDO_COUNTER_EMCY;
            emcy.manufacturer[1] = expected
                .last()
                .map_or(0, |last| CounterSequence::PDO.successor(last));
            emcy.manufacturer[2] = command.counter;
            self.emcy(&emcy, out);
            command.force_n = [0.0; AXES];
            command.enable = false;
        }
        // The timeout guards a driving amplifier: a disabled command (zero force) arms nothing,
        // so the daemon's first, disabled RPDO at activation cannot time out before its loop
        // starts.
        self.last_rpdo_ns = command.enable.then_some(now_ns);
        self.report.rpdos_received += 1;
        self.report.rpdos_enabled += u64::from(command.enable);
        self.command = command;
        self.new_command = true;
        if self.apply == AmplifierApply::Arrival
            && let Some((sync_ns, sample_s)) = self.last_sync
        {
            let after_sync_s = now_ns.saturating_sub(sync_ns) as f64 * 1e-9 + self.added_wire_s;
            self.apply_command(
                sample_s + after_sync_s + self.processing_s,
                sample_s,
                after_sync_s,
            );
        }
    }

    /// The amplifier outputs the current command from plant time `at_s` on (zero force unless
    /// operational and enabled); `sample_s` is the plant time of the sample it answers, and
    /// `clock_delay_s` the delay measured on the clock.
    fn apply_command(&mut self, at_s: f64, sample_s: f64, clock_delay_s: f64) {
        let drive = self.state(Node::Amplifier) == NmtState::Operational && self.command.enable;
        let force = if drive {
            self.command.force_n
        } else {
            [0.0; AXES]
        };
        self.plant.schedule_force(at_s, force);
        self.report.actuation_delay_us.push((at_s - sample_s) * 1e6);
        self.report
            .actuation_delay_clock_us
            .push((clock_delay_s + self.processing_s) * 1e6);
    }

    fn on_sync(&mut self, now_ns: u64, out: &mut Vec<DeviceAction>) {
        if self.cycle == CycleMode::Probe {
            // A probe-timed probe answers no SYNC (and none should be on the bus).
            self.report.ignored_frames += 1;
            return;
        }
        let k = self.report.syncs;
        self.report.syncs += 1;
        self.sample(k, now_ns, out);
    }

    /// Sample `k` at `now_ns` (a SYNC, or the probe's own clock): the plant runs one tick to
    /// it, the latched command acts (sync mode), the probe answers.
    fn sample(&mut self, k: u64, now_ns: u64, out: &mut Vec<DeviceAction>) {
        if k > 0 {
            self.advance_plant();
        }
        let sample_s = self.plant.time_s();
        if self.apply == AmplifierApply::Sync
            && self.new_command
            && let Some((sync_ns, previous_sample_s)) = self.last_sync
        {
            // The RPDO latched since the last SYNC (it answers that SYNC's sample) acts now.
            let clock_delay_s = now_ns.saturating_sub(sync_ns) as f64 * 1e-9;
            self.apply_command(
                sample_s + self.processing_s,
                previous_sample_s,
                clock_delay_s,
            );
        }
        self.new_command = false;
        self.last_sync = Some((now_ns, sample_s));
        if self.inject_faults(k, out) {
            return;
        }
        // Sample every SYNC (the probe's noise stream then matches the simulated backend's,
        // which samples every cycle); answer only when operational.
        let readings = [self.plant.probe(0), self.plant.probe(1)];
        if self.state(Node::Probe) != NmtState::Operational {
            return;
        }
        let counter = self
            .stale_counter
            .unwrap_or_else(|| self.tpdo_counter.next_value());
        let sample = ProbeSample {
            displacement_m: [readings[0].displacement_m, readings[1].displacement_m],
            status: ProbeStatus {
                range_error: [readings[0].device_fault, readings[1].device_fault],
                sensor_fault: self.sensor_fault,
            },
            counter,
        };
        if self.faults.spoof_tpdo_after == Some(k) {
            // A third node's forgery, first on the wire: the right counter, a wrong value.
            let mut spoof = sample;
            spoof.displacement_m[0] += SPOOF_OFFSET_M;
            if let Ok(encoded) = self.codec.encode_tpdo(&spoof) {
                out.push(DeviceAction::Send(encoded.frame));
            }
            self.mark("spoofed TPDO before the real one", k);
        }
        // NaN cannot come out of the plant's probe; a refused sample is simply not sent.
        if let Ok(encoded) = self.codec.encode_tpdo(&sample) {
            out.push(DeviceAction::Send(encoded.frame));
            self.last_tpdo_counter = Some(counter);
            self.report.tpdos_sent += 1;
            if self.faults.duplicate_tpdo_after == Some(k) {
                out.push(DeviceAction::Send(encoded.frame));
                self.mark("TPDO sent twice", k);
            }
        }
        if self.faults.block_transmit_after == Some(k) {
            out.push(DeviceAction::BlockTransmitQueue);
            self.mark("daemon's transmit queue blocked", k);
        }
        if self.faults.foreign_sync_after.is_some_and(|n| k >= n) {
            // A second SYNC producer (this node's own probe does not hear it).
            if let Ok(sync) = self.codec.encode_sync(None) {
                out.push(DeviceAction::Send(sync));
            }
            if self.faults.foreign_sync_after == Some(k) {
                self.mark("foreign SYNC source", k);
            }
        }
        if self.faults.nmt_reset_amplifier_after == Some(k) {
            // A third party resets the amplifier: the frame goes on the bus, and the
            // amplifier (on that bus) hears it.
            let amplifier = self.codec.node_id(Node::Amplifier);
            if let Ok(nmt) = self.codec.encode_nmt(NmtCommand::ResetNode, amplifier) {
                out.push(DeviceAction::Send(nmt));
            }
            self.on_nmt(NmtCommand::ResetNode, amplifier, out);
            self.mark("third-party NMT reset of the amplifier", k);
        }
    }

    /// The plant runs one tick, to this SYNC, with the commands scheduled so far.
    fn advance_plant(&mut self) {
        if !self.new_command {
            self.report.ticks_without_new_rpdo += 1;
        }
        if self.state(Node::Amplifier) != NmtState::Operational {
            // A stopped or rebooted amplifier outputs nothing.
            let now_s = self.plant.time_s();
            self.plant.schedule_force(now_s, [0.0; AXES]);
        }
        self.plant.advance();
        let truth = self.plant.last_truth();
        let x = [truth[0].displacement_m, truth[1].displacement_m];
        self.stats.push(x);
        if let Some(trace) = self.trace.as_mut() {
            trace.push(x);
        }
    }

    /// Starts the faults due at SYNC `k`; true when the nodes went silent.
    fn inject_faults(&mut self, k: u64, out: &mut Vec<DeviceAction>) -> bool {
        let due = |after: Option<u64>| after == Some(k);
        let f = self.faults;
        if due(f.stale_counter_after) {
            self.stale_counter = self.last_tpdo_counter.or(Some(0));
            self.mark("stale TPDO counter", k);
        }
        if due(f.heartbeat_loss_after) {
            self.amplifier_heartbeat_stopped = true;
            self.mark("amplifier heartbeat stopped", k);
        }
        if due(f.emcy_after) {
            self.emcy(&AMPLIFIER_EMCY, out);
            self.mark("amplifier EMCY 0x2310", k);
        }
        if due(f.sensor_fault_after) {
            self.sensor_fault = true;
            self.mark("probe sensor fault", k);
        }
        if due(f.bus_off_after) {
            out.push(DeviceAction::SendError(BUS_OFF_ERROR_FRAME));
            self.report.bus_off_signalled_by = Some("error frame");
            self.mark("bus off", k);
            self.silent = true;
        }
        if due(f.silent_after) {
            self.mark("silent", k);
            self.silent = true;
        }
        if due(f.probe_clock_stop_after) {
            self.mark("probe clock stopped", k);
            self.probe_clock_stopped = true;
            self.next_sample_ns = None;
            return true;
        }
        self.silent
    }

    fn mark(&mut self, what: &'static str, k: u64) {
        self.report.fault = Some((what, k));
    }
}

/// A plant that holds still (identity dynamics, no noise, no disturbance): the tests
/// here are about the protocol, and the truth records the force applied.
#[cfg(test)]
pub(crate) fn still_plant_spec() -> SimPlantSpec {
    use crate::sim::{AxisPlantSpec, ForceModelSpec, MicrohardnessSpec, ProbeSpec};
    let axis = AxisPlantSpec {
        tool_a_c: [[0.0, 0.0], [0.0, 0.0]],
        tool_b_c: [0.0, 0.0],
        tool_a: [[1.0, 0.0], [0.0, 1.0]],
        tool_b: [0.0, 0.0],
        stiffness_in_tool_n_per_m: 0.0,
        stroke_limit_m: 25e-6,
        force_limit_n: 365.0,
        force_model: ForceModelSpec {
            a: vec![vec![0.0]],
            b: vec![0.0],
            c: vec![0.0],
            d: 0.0,
        },
        static_force_n: 0.0,
        operating_point_m: 0.0,
        cutting_force_feedback: false,
        modes: Vec::new(),
        probe: ProbeSpec {
            relative_noise: 0.0,
            noise_floor_m: 0.0,
            resolution_m: 1e-9,
            range_m: 1e-4,
        },
    };
    SimPlantSpec {
        tick_s: 1.0 / 2800.0,
        oversample: 1,
        seed: 1,
        actuation_delay_s: 0.0,
        axes: [axis.clone(), axis],
        microhardness: MicrohardnessSpec {
            mean_hv: 100.0,
            sigma_s_hv: 0.0,
            hold_s: 1.0,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frames(actions: &[DeviceAction]) -> Vec<RawFrame> {
        actions
            .iter()
            .filter_map(|a| match a {
                DeviceAction::Send(f) => Some(*f),
                _ => None,
            })
            .collect()
    }

    fn test_spec() -> SimPlantSpec {
        still_plant_spec()
    }

    fn started(faults: DeviceFaults) -> (DeviceEmulator, Codec) {
        let config = CanConfig::default();
        let codec = Codec::new(&config).expect("valid");
        let mut emu = DeviceEmulator::new(&config, test_spec(), faults, true).expect("valid");
        let mut out = Vec::new();
        emu.boot(0, &mut out);
        let boot = frames(&out);
        assert_eq!(boot.len(), 2, "two boot-up messages");
        assert_eq!(
            codec.decode(&boot[0]),
            Ok(Message::Heartbeat {
                node: Node::Probe,
                state: NmtState::BootUp
            })
        );
        out.clear();
        let start = codec.encode_nmt(NmtCommand::Start, 0).expect("valid");
        emu.on_frame(&start, 0, &mut out);
        assert_eq!(emu.state(Node::Probe), NmtState::Operational);
        assert_eq!(emu.state(Node::Amplifier), NmtState::Operational);
        (emu, codec)
    }

    /// 2800 Hz in ns.
    const PERIOD_NS: u64 = 357_143;

    /// SYNC number `emu.report().syncs`, at its period boundary.
    fn sync(emu: &mut DeviceEmulator, codec: &Codec) -> Vec<DeviceAction> {
        let mut out = Vec::new();
        let now = emu.report().syncs * PERIOD_NS;
        emu.on_frame(&codec.encode_sync(None).expect("valid"), now, &mut out);
        out
    }

    fn rpdo_frame(codec: &Codec, force: f64, enable: bool, counter: u8) -> RawFrame {
        let c = ForceCommand {
            force_n: [force, 0.0],
            enable,
            counter,
        };
        codec.encode_rpdo(&c).expect("valid").frame
    }

    fn tpdo_counter(codec: &Codec, actions: &[DeviceAction]) -> Option<u8> {
        frames(actions).iter().find_map(|f| match codec.decode(f) {
            Ok(Message::Tpdo(s)) => Some(s.counter),
            _ => None,
        })
    }

    #[test]
    fn each_sync_is_one_tick_and_one_tpdo() {
        let (mut emu, codec) = started(DeviceFaults::default());
        for k in 0..5_u8 {
            let out = sync(&mut emu, &codec);
            assert_eq!(tpdo_counter(&codec, &out), Some(k));
        }
        assert_eq!(
            emu.plant().tick(),
            4,
            "the first SYNC samples, each later one steps first"
        );
        assert_eq!(emu.report().ticks_without_new_rpdo, 4);
    }

    #[test]
    fn in_sync_mode_a_command_acts_one_period_after_its_sample() {
        let (mut emu, codec) = started(DeviceFaults::default());
        sync(&mut emu, &codec); // SYNC 0: sample 0
        let mut out = Vec::new();
        emu.on_frame(&rpdo_frame(&codec, 50.0, true, 0), 100_000, &mut out);
        sync(&mut emu, &codec); // SYNC 1: the tick 0..1 ran; the command is latched now
        assert_eq!(
            emu.plant().last_truth()[0].actuator_force_n,
            0.0,
            "not before the next SYNC"
        );
        emu.on_frame(
            &rpdo_frame(&codec, 20.0, false, 1),
            PERIOD_NS + 100_000,
            &mut out,
        );
        sync(&mut emu, &codec); // SYNC 2: the tick 1..2 had 50 N from SYNC 1 + 20 us on
        let processing_s = 20e-6;
        let tick_s = 1.0 / 2800.0;
        let mean = 50.0 * (tick_s - processing_s) / tick_s;
        let got = emu.plant().last_truth()[0].actuator_force_n;
        assert!((got - mean).abs() < 1e-9, "{got} vs {mean}");
        sync(&mut emu, &codec); // the disabled command took over at SYNC 2 + 20 us
        let got = emu.plant().last_truth()[0].actuator_force_n;
        assert!((got - 50.0 * processing_s / tick_s).abs() < 1e-9, "{got}");
        emu.on_frame(&rpdo_frame(&codec, 0.0, false, 1), 4 * PERIOD_NS, &mut out);
        assert_eq!(
            emu.report().rpdo_counter_errors,
            1,
            "a repeated counter is counted"
        );
        let d = emu.report().actuation_delay_us;
        assert_eq!(d.count, 2);
        assert!(
            (d.min - (tick_s + processing_s) * 1e6).abs() < 1e-6,
            "{d:?}"
        );
        assert!((d.max - d.min).abs() < 1e-6, "{d:?}");
    }

    #[test]
    fn in_arrival_mode_a_command_acts_when_it_arrives() {
        let config = CanConfig {
            amplifier_apply: AmplifierApply::Arrival,
            amplifier_processing_us: 30,
            ..CanConfig::default()
        };
        let codec = Codec::new(&config).expect("valid");
        let mut emu =
            DeviceEmulator::new(&config, still_plant_spec(), DeviceFaults::default(), false)
                .expect("valid");
        let mut out = Vec::new();
        emu.boot(0, &mut out);
        emu.on_frame(
            &codec.encode_nmt(NmtCommand::Start, 0).expect("valid"),
            0,
            &mut out,
        );
        sync(&mut emu, &codec); // sample 0 at t = 0
        emu.on_frame(&rpdo_frame(&codec, 50.0, true, 0), 150_000, &mut out);
        sync(&mut emu, &codec);
        // 50 N from 150 us + 30 us on, within the first tick.
        let tick_s = 1.0 / 2800.0;
        let want = 50.0 * (tick_s - 180e-6) / tick_s;
        let got = emu.plant().last_truth()[0].actuator_force_n;
        assert!((got - want).abs() < 1e-9, "{got} vs {want}");
        let d = emu.report().actuation_delay_us;
        assert_eq!(d.count, 1);
        assert!((d.mean - 180.0).abs() < 1e-6, "{d:?}");
        assert_eq!(emu.report().amplifier_apply, "arrival");
    }

    fn emcy_codes(codec: &Codec, actions: &[DeviceAction]) -> Vec<(u16, [u8; 5])> {
        frames(actions)
            .iter()
            .filter_map(|f| match codec.decode(f) {
                Ok(Message::Emcy { emcy, .. }) => Some((emcy.error_code, emcy.manufacturer)),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn the_rpdo_timeout_drops_the_command_with_an_emcy() {
        let (mut emu, codec) = started(DeviceFaults::default());
        sync(&mut emu, &codec);
        let mut out = Vec::new();
        emu.on_frame(&rpdo_frame(&codec, 50.0, true, 0), 100_000, &mut out);
        sync(&mut emu, &codec);
        sync(&mut emu, &codec);
        assert!(emu.plant().actuator_force_n()[0] > 49.0, "driving");
        let timeout_ns = u64::from(CanConfig::default().amplifier_rpdo_timeout_us) * 1_000;
        assert_eq!(emu.next_deadline_ns(), 100_000 + timeout_ns);
        emu.on_time(100_000 + timeout_ns - 1, &mut out);
        assert!(emcy_codes(&codec, &out).is_empty(), "not yet");
        emu.on_time(100_000 + timeout_ns, &mut out);
        assert_eq!(emcy_codes(&codec, &out), [(0x8250, [0; 5])]);
        let report = emu.report();
        assert_eq!(report.rpdo_timeouts, 1);
        assert!(!report.last_command_enabled);
        sync(&mut emu, &codec);
        assert_eq!(emu.plant().actuator_force_n(), [0.0, 0.0], "zero output");
        // Once: the timer runs again only from the next RPDO, whose counter is taken as is.
        out.clear();
        emu.on_time(u64::MAX / 2, &mut out);
        assert!(emcy_codes(&codec, &out).is_empty());
        emu.on_frame(&rpdo_frame(&codec, 0.0, false, 9), 10 * PERIOD_NS, &mut out);
        assert_eq!(emu.report().rpdo_counter_errors, 0);
    }

    #[test]
    fn a_disabled_command_arms_no_rpdo_timeout() {
        let (mut emu, codec) = started(DeviceFaults::default());
        let mut out = Vec::new();
        emu.on_frame(&rpdo_frame(&codec, 0.0, false, 0), 0, &mut out);
        assert_eq!(
            emu.next_deadline_ns(),
            100_000_000,
            "only the next heartbeat"
        );
        emu.on_time(50_000_000, &mut out);
        assert!(emcy_codes(&codec, &out).is_empty());
    }

    #[test]
    fn an_rpdo_counter_error_acts_as_zero_force_with_an_emcy() {
        let (mut emu, codec) = started(DeviceFaults::default());
        sync(&mut emu, &codec);
        let mut out = Vec::new();
        emu.on_frame(&rpdo_frame(&codec, 50.0, true, 0), 100_000, &mut out);
        sync(&mut emu, &codec);
        emu.on_frame(
            &rpdo_frame(&codec, 50.0, true, 2),
            PERIOD_NS + 100_000,
            &mut out,
        );
        assert_eq!(emcy_codes(&codec, &out), [(0x8200, [1, 1, 2, 0, 0])]);
        assert!(!emu.report().last_command_enabled);
        sync(&mut emu, &codec);
        sync(&mut emu, &codec);
        assert_eq!(emu.plant().actuator_force_n(), [0.0, 0.0]);
        // The sequence goes on from the value received.
        emu.on_frame(
            &rpdo_frame(&codec, 5.0, true, 3),
            3 * PERIOD_NS + 100_000,
            &mut out,
        );
        assert!(emu.report().last_command_enabled);
        assert_eq!(emu.report().rpdo_counter_errors, 1);
    }

    #[test]
    fn an_nmt_reset_drops_the_amplifiers_command() {
        let (mut emu, codec) = started(DeviceFaults::default());
        sync(&mut emu, &codec);
        let mut out = Vec::new();
        emu.on_frame(&rpdo_frame(&codec, 50.0, true, 0), 100_000, &mut out);
        sync(&mut emu, &codec);
        out.clear();
        let reset = codec
            .encode_nmt(NmtCommand::ResetNode, 0x20)
            .expect("valid");
        emu.on_frame(&reset, PERIOD_NS + 1, &mut out);
        assert_eq!(
            frames(&out)
                .iter()
                .map(|f| codec.decode(f))
                .collect::<Vec<_>>(),
            [Ok(Message::Heartbeat {
                node: Node::Amplifier,
                state: NmtState::BootUp
            })]
        );
        assert_eq!(emu.state(Node::Amplifier), NmtState::PreOperational);
        assert_eq!(emu.state(Node::Probe), NmtState::Operational);
        let report = emu.report();
        assert!(!report.last_command_enabled);
        assert_eq!(report.last_command_force_N, [0.0, 0.0]);
        sync(&mut emu, &codec);
        sync(&mut emu, &codec);
        assert_eq!(emu.plant().actuator_force_n(), [0.0, 0.0]);
        // Restarted, it drives again only with a new RPDO.
        let start = codec.encode_nmt(NmtCommand::Start, 0x20).expect("valid");
        emu.on_frame(&start, 3 * PERIOD_NS + 1, &mut out);
        sync(&mut emu, &codec);
        assert_eq!(emu.plant().actuator_force_n(), [0.0, 0.0]);
    }

    #[test]
    fn counters_start_at_zero_after_each_nmt_start() {
        let (mut emu, codec) = started(DeviceFaults::default());
        for _ in 0..5 {
            sync(&mut emu, &codec);
        }
        let mut out = Vec::new();
        emu.on_frame(
            &codec.encode_nmt(NmtCommand::Start, 0).expect("valid"),
            0,
            &mut out,
        );
        assert_eq!(tpdo_counter(&codec, &sync(&mut emu, &codec)), Some(0));
        // The amplifier takes the first counter after the start as is.
        emu.on_frame(&rpdo_frame(&codec, 1.0, true, 7), 6 * PERIOD_NS, &mut out);
        assert_eq!(emu.report().rpdo_counter_errors, 0);
    }

    #[test]
    fn a_probe_not_operational_does_not_answer_sync() {
        let (mut emu, codec) = started(DeviceFaults::default());
        let mut out = Vec::new();
        emu.on_frame(
            &codec
                .encode_nmt(NmtCommand::EnterPreOperational, 0x10)
                .expect("valid"),
            0,
            &mut out,
        );
        assert_eq!(tpdo_counter(&codec, &sync(&mut emu, &codec)), None);
    }

    #[test]
    fn a_spoofed_tpdo_goes_out_just_before_the_real_one() {
        let (mut emu, codec) = started(DeviceFaults {
            spoof_tpdo_after: Some(2),
            ..DeviceFaults::default()
        });
        sync(&mut emu, &codec);
        sync(&mut emu, &codec);
        let samples: Vec<ProbeSample> = frames(&sync(&mut emu, &codec))
            .iter()
            .filter_map(|f| match codec.decode(f) {
                Ok(Message::Tpdo(s)) => Some(s),
                _ => None,
            })
            .collect();
        assert_eq!(samples.len(), 2);
        assert_eq!(samples[0].counter, samples[1].counter);
        let offset = samples[0].displacement_m[0] - samples[1].displacement_m[0];
        assert!((offset - SPOOF_OFFSET_M).abs() < 1e-9, "{offset}");
    }

    #[test]
    fn silent_after_n_stops_everything() {
        let (mut emu, codec) = started(DeviceFaults {
            silent_after: Some(3),
            ..DeviceFaults::default()
        });
        for _ in 0..3 {
            assert!(tpdo_counter(&codec, &sync(&mut emu, &codec)).is_some());
        }
        assert!(sync(&mut emu, &codec).is_empty());
        let mut out = Vec::new();
        emu.on_time(u64::MAX / 2, &mut out);
        assert!(out.is_empty(), "no heartbeat either");
        assert_eq!(emu.report().fault, Some(("silent", 3)));
    }

    #[test]
    fn stale_counter_repeats_the_last_one() {
        let (mut emu, codec) = started(DeviceFaults {
            stale_counter_after: Some(2),
            ..DeviceFaults::default()
        });
        let counters: Vec<_> = (0..5)
            .map(|_| tpdo_counter(&codec, &sync(&mut emu, &codec)))
            .collect();
        assert_eq!(counters, [Some(0), Some(1), Some(1), Some(1), Some(1)]);
    }

    #[test]
    fn bus_off_sends_an_error_frame_then_falls_silent() {
        let (mut emu, codec) = started(DeviceFaults {
            bus_off_after: Some(1),
            ..DeviceFaults::default()
        });
        sync(&mut emu, &codec);
        let out = sync(&mut emu, &codec);
        assert_eq!(out, [DeviceAction::SendError(BUS_OFF_ERROR_FRAME)]);
        assert!(sync(&mut emu, &codec).is_empty());
        let mut fallback = Vec::new();
        emu.error_frame_refused(&mut fallback);
        let emcy = frames(&fallback);
        assert!(matches!(
            codec.decode(&emcy[0]),
            Ok(Message::Emcy {
                node: Node::Amplifier,
                ..
            })
        ));
    }

    #[test]
    fn heartbeat_loss_silences_only_the_amplifier() {
        let (mut emu, codec) = started(DeviceFaults {
            heartbeat_loss_after: Some(0),
            ..DeviceFaults::default()
        });
        assert!(
            tpdo_counter(&codec, &sync(&mut emu, &codec)).is_some(),
            "PDOs go on"
        );
        let mut out = Vec::new();
        emu.on_time(u64::MAX / 2, &mut out);
        let beats = frames(&out);
        assert_eq!(beats.len(), 1);
        assert_eq!(
            codec.decode(&beats[0]),
            Ok(Message::Heartbeat {
                node: Node::Probe,
                state: NmtState::Operational
            })
        );
    }
}

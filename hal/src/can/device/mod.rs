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

mod amplifier;
mod faults;
mod nmt;
mod probe;
mod report;
#[cfg(test)]
mod test_plant;

pub use amplifier::{RPDO_COUNTER_EMCY, RPDO_TIMEOUT_EMCY};
pub use faults::{
    AMPLIFIER_EMCY, BUS_OFF_ERROR_FRAME, BUS_OFF_FALLBACK_EMCY, DeviceFaults, SPOOF_OFFSET_M,
};
pub use report::{DelayStats, DeviceReport};
#[cfg(test)]
pub(crate) use test_plant::still_plant_spec;

use report::RunningStats;

use super::RawFrame;
use super::codec::{
    Codec, CounterCheck, CounterProducer, CounterSequence, ForceCommand, Message, NmtState, Node,
};
use super::config::{AmplifierApply, CanConfig, ConfigErrors};
use super::io::ErrorFrame;
use super::wire::CycleMode;
use crate::AXES;
use crate::sim::{SimPlant, SimPlantSpec};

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

    /// The plant (tests).
    pub fn plant(&self) -> &SimPlant {
        &self.plant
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

    /// Handles one frame received at `now_ns` (the clock the caller keeps: CLOCK_MONOTONIC in
    /// `can-device`, the simulated clock of an [`super::EmulatedBus`]).
    pub fn on_frame(&mut self, frame: &RawFrame, now_ns: u64, out: &mut Vec<DeviceAction>) {
        self.report.frames_received += 1;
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
}

#[cfg(test)]
mod tests;

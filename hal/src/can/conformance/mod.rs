//! The conformance kit for a CAN device (`lathe-avc can-conformance`). It plays the daemon's side
//! (NMT master, SYNC producer, RPDO sender) against a probe node and an amplifier node on a
//! SocketCAN interface, checks them against "What a device must do" in the guide's CAN
//! protocol section (hal/src/can/PROTOCOL.md), and prints a pass/fail table; the exit code is 1
//! when any MUST fails.
//!
//! The amplifier's output is not on the bus, so the kit watches it through the probe: the
//! actuator moves the tool the probe measures. A force step of a quarter of the force limit
//! moves a tool of the config's stiffness by several um, well above the probe's noise and the
//! machine's vibration, which gives the sign convention, the axis mapping, when a command is
//! applied (the first sample that shows the step), and zero output after an RPDO timeout and
//! after an NMT reset. Time limits come from the config (`tpdo_timeout_us`,
//! `heartbeat_period_ms`, `heartbeat_timeout_ms`, `amplifier_rpdo_timeout_us`); with
//! `emulated_bus` (a bus inside a software-emulated machine) only sequence checks are tight.

mod kit;
mod phases;
mod report;

pub use report::{CheckResult, ConformanceReport, Level, table};

use crate::AXES;
use crate::can::{CanConfig, CanIo, Codec, CounterProducer, CounterSequence, MessageKind, Node};
use kit::Kit;

/// The identifiers the kit receives: the device's frames, and the master's (another master's).
pub fn receive_ids(codec: &Codec) -> [u32; 8] {
    [
        codec.cob_id(MessageKind::Tpdo),
        codec.cob_id(MessageKind::Heartbeat(Node::Probe)),
        codec.cob_id(MessageKind::Heartbeat(Node::Amplifier)),
        codec.cob_id(MessageKind::Emcy(Node::Probe)),
        codec.cob_id(MessageKind::Emcy(Node::Amplifier)),
        codec.cob_id(MessageKind::Sync),
        codec.cob_id(MessageKind::Rpdo),
        codec.cob_id(MessageKind::Nmt),
    ]
}

/// Whether no MUST failed.
pub fn passes(checks: &[CheckResult]) -> bool {
    checks.iter().all(|c| c.pass || c.level == Level::Should)
}

/// What the kit needs of the machine behind the device: the loop's rate and, per axis, the
/// actuator's force limit and the tool's stiffness (the force step and the deflection it gives).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Machine {
    /// The loop's rate, Hz (the SYNC period).
    pub loop_rate_hz: f64,
    /// Per axis, the actuator's force limit, N.
    pub force_limit_n: [f64; AXES],
    /// Per axis, the tool's stiffness, N/m.
    pub stiffness_n_per_m: [f64; AXES],
}

/// Runs every check against the device behind `io` (the bus of `can`, the tool of `machine`).
pub fn check_device<I: CanIo>(
    io: I,
    machine: &Machine,
    can: &CanConfig,
) -> Result<Vec<CheckResult>, String> {
    let codec = Codec::new(can).map_err(|e| format!("CAN config: {e}"))?;
    let period_ns = (1e9 / machine.loop_rate_hz).round() as u64;
    let mut kit = Kit {
        io,
        codec,
        tpdo_timeout_ns: u64::from(can.tpdo_timeout_us) * 1_000,
        can: can.clone(),
        period_ns,
        next_sync_ns: 0,
        rpdo_counter: CounterProducer::new(CounterSequence::PDO),
        heartbeats: Vec::new(),
        emcys: Vec::new(),
        extra_tpdos: 0,
        foreign: 0,
        undecodable: Vec::new(),
        awaiting: false,
    };
    // A quarter of the force limit (within the RPDO's full scale): a static deflection of
    // several um on the tool of the config.
    let full_scale = can.rpdo_layout().full_scale_n();
    let force: [f64; AXES] =
        std::array::from_fn(|i| (0.25 * machine.force_limit_n[i]).min(0.9 * full_scale));
    let deflection: [f64; AXES] = std::array::from_fn(|i| force[i] / machine.stiffness_n_per_m[i]);
    phases::run_all(&mut kit, force, deflection)
}

//! [`CanConfig`]: every id, node id, bit rate, scaling and byte offset of the protocol.
//!
//! It deserializes with serde (unknown keys are refused, missing keys take the defaults
//! documented in `PROTOCOL.md`) and [`CanConfig::validate`] checks it as a whole, naming
//! the offending key in each error. Validation allocates; it runs once at config load,
//! never in the control loop.

mod errors;
mod ids_and_rates;
mod layout;
mod layout_check;
mod timing;

pub use errors::{ConfigError, ConfigErrors};
pub use layout::{RpdoLayout, TpdoLayout};

use errors::push;

use serde::{Deserialize, Serialize};

use super::wire::{BitRates, CycleBudget, CycleMode, frame_bits};

/// Highest CANopen node id.
pub const MAX_NODE_ID: u8 = 127;

/// Highest SYNC counter overflow value CiA 301 allows (object 0x1019).
pub const MAX_SYNC_COUNTER_OVERFLOW: u8 = 240;

/// Linux interface names hold at most 15 characters (IFNAMSIZ - 1).
const MAX_INTERFACE_NAME_LEN: usize = 15;

/// Fastest data-phase bit rate accepted (CAN FD transceivers reach 8 to 12 Mbit/s).
const MAX_DATA_BITRATE_BIT_PER_S: u32 = 16_000_000;

/// Longest amplifier processing time or compute allowance accepted, us (a delay of that order
/// is more than the design's four loop periods at any useful rate).
const MAX_NODE_TIME_US: u32 = 10_000;

/// Fastest nominal (arbitration) bit rate ISO 11898 allows.
const MAX_NOMINAL_BITRATE_BIT_PER_S: u32 = 1_000_000;

/// The CAN bus, the two nodes on it, and the wire format of every frame.
///
/// Field names carry their unit. Defaults (see [`Default`]) are the CiA 301 pre-defined
/// connection set for a probe at node 0x10 and an amplifier at node 0x20 on a classic
/// 1 Mbit/s bus.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CanConfig {
    /// SocketCAN interface, e.g. "can0" or "vcan0".
    pub interface: String,
    /// Send PDOs (and every frame this codec builds) as CAN FD frames with bit-rate switch.
    pub fd: bool,
    /// Nominal (arbitration-phase) bit rate; the only rate of a classic bus.
    pub bitrate_bit_per_s: u32,
    /// Data-phase bit rate of CAN FD frames; ignored when `fd` is false.
    pub data_bitrate_bit_per_s: u32,
    /// Highest bus load the control cycle may take (0.5 = 50 %, the usual design margin).
    pub max_bus_load_fraction: f64,
    /// COB-ID of NMT commands (CiA 301: 0x000).
    pub nmt_cob_id: u16,
    /// COB-ID of SYNC (CiA 301: 0x080).
    pub sync_cob_id: u16,
    /// SYNC counter overflow value: 0 = SYNC has no data byte; 2..=240 = SYNC carries a
    /// counter running 1..=this value (CiA 301 object 0x1019).
    pub sync_counter_overflow: u8,
    /// EMCY COB-ID of a node is this plus its node id (CiA 301: 0x080).
    pub emcy_cob_id_base: u16,
    /// Heartbeat COB-ID of a node is this plus its node id (CiA 301: 0x700).
    pub heartbeat_cob_id_base: u16,
    /// Node id of the displacement probe (1..=127).
    pub probe_node_id: u8,
    /// Node id of the actuator amplifier (1..=127).
    pub amplifier_node_id: u8,
    /// COB-ID of the probe's TPDO; absent = 0x180 + `probe_node_id` (TPDO1 default).
    pub tpdo_cob_id: Option<u16>,
    /// COB-ID of the amplifier's RPDO; absent = 0x200 + `amplifier_node_id` (RPDO1 default).
    pub rpdo_cob_id: Option<u16>,
    /// TPDO layout on a classic bus (`fd` false).
    pub tpdo_classic: TpdoLayout,
    /// TPDO layout on a CAN FD bus (`fd` true).
    pub tpdo_fd: TpdoLayout,
    /// RPDO layout on a classic bus.
    pub rpdo_classic: RpdoLayout,
    /// RPDO layout on a CAN FD bus.
    pub rpdo_fd: RpdoLayout,
    /// How long after sending SYNC the daemon waits for the probe's TPDO.
    pub tpdo_timeout_us: u32,
    /// Heartbeat producer time the nodes are configured with (for the bus budget).
    pub heartbeat_period_ms: u32,
    /// A node whose heartbeat is older than this is lost (heartbeat consumer time).
    pub heartbeat_timeout_ms: u32,
    /// The TPDO scaling must represent at least +/- this displacement without clipping.
    pub required_displacement_range_m: f64,
    /// The RPDO scaling must represent at least +/- this force (the actuator's limit).
    pub required_force_range_n: f64,
    /// The bus is emulated inside a software-emulated machine (the qemu TCG test), where
    /// wall-clock timing means nothing: the TPDO timeout may then exceed the loop period
    /// (the loop overruns its deadlines, counted, while SYNC/TPDO lockstep keeps the control
    /// deterministic). Never on a real bus; the daemon refuses it with
    /// `realtime.require_realtime = true`.
    pub emulated_bus: bool,
    /// Only with `emulated_bus`: every clock of the CAN stack (the probe's sampling clock,
    /// the TPDO windows, timeouts, receive timestamps) runs this many times slower than the
    /// wall clock, in the daemon and in the device emulator alike. A software-emulated machine
    /// needs about 2 ms of wall time per cycle; with the clocks slowed down by more than that
    /// over the period, a probe-timed cycle keeps its real timing relations (late, early,
    /// drift, the delay from sample to actuation) in the slowed time. 1 = real time.
    pub time_dilation: u32,
    /// Before its first frame, `activate` listens for another master (its SYNC, RPDOs, NMT,
    /// or TPDOs answering its SYNC) for max(3 loop periods, `heartbeat_period_ms`) and
    /// refuses, having sent nothing, when it hears one. `false` (only with `emulated_bus`: a
    /// test that shows what the listen prevents) talks at once.
    pub listen_before_talk: bool,
    /// When the amplifier applies a force command it received: at the next SYNC (cyclic
    /// synchronous, as CiA 402 drives do: the delay from sample to force is one period) or on
    /// arrival.
    pub amplifier_apply: AmplifierApply,
    /// The amplifier's own time from taking a command to the force acting (output stage,
    /// current loop), us.
    pub amplifier_processing_us: u32,
    /// The daemon's time from the TPDO's arrival to sending the RPDO (kernel delivery, wake,
    /// the law), us: the delay model's allowance in `arrival` mode.
    pub compute_allowance_us: u32,
    /// The amplifier's RPDO timeout (the event timer of its RPDO, CiA 301): with no RPDO for
    /// this long while operational it outputs zero force and sends EMCY 0x8250, us. At least
    /// two loop periods; at most [`MAX_RPDO_TIMEOUT_US`] unless `emulated_bus`.
    pub amplifier_rpdo_timeout_us: u32,
    /// What starts a cycle: the daemon's SYNC (`sync`) or the probe's own sampling clock
    /// (`probe`: the probe sends its TPDO unprompted every period, the daemon answers it).
    pub cycle: CycleMode,
    /// Probe-timed cycle: a TPDO later than this fraction of the period after its expected
    /// arrival is a missed cycle.
    pub probe_late_fraction: f64,
    /// Probe-timed cycle: a TPDO earlier than this fraction of the period before its expected
    /// arrival is a fault (a second producer, or a probe clock gone wrong).
    pub probe_early_fraction: f64,
    /// Probe-timed cycle: the probe's period may differ from the loop period by at most this
    /// much, ppm (measured over [`PROBE_DRIFT_WINDOW_CYCLES`] cycles).
    pub probe_drift_tolerance_ppm: f64,
    /// Probe-timed cycle: this many missed cycles in a row is the loss of the probe's clock.
    pub probe_lost_cycles: u32,
}

/// The probe's period is measured over this many cycles (probe-timed cycle).
pub const PROBE_DRIFT_WINDOW_CYCLES: u64 = 512;

/// Largest [`CanConfig::time_dilation`].
pub const MAX_TIME_DILATION: u32 = 1000;

/// Longest amplifier RPDO timeout accepted on a real bus, us: an amplifier that holds its last
/// force longer after the daemon went quiet is not protected by it.
pub const MAX_RPDO_TIMEOUT_US: u32 = 100_000;

/// When the amplifier applies a received force command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AmplifierApply {
    /// Latch the command and apply it at the next SYNC (cyclic synchronous mode).
    #[default]
    Sync,
    /// Apply the command when it arrives (plus the processing time).
    Arrival,
}

impl Default for CanConfig {
    fn default() -> Self {
        CanConfig {
            interface: "can0".to_owned(),
            fd: false,
            bitrate_bit_per_s: 1_000_000,
            data_bitrate_bit_per_s: 5_000_000,
            max_bus_load_fraction: 0.5,
            nmt_cob_id: 0x000,
            sync_cob_id: 0x080,
            sync_counter_overflow: 0,
            emcy_cob_id_base: 0x080,
            heartbeat_cob_id_base: 0x700,
            probe_node_id: 0x10,
            amplifier_node_id: 0x20,
            tpdo_cob_id: None,
            rpdo_cob_id: None,
            tpdo_classic: TpdoLayout::CLASSIC,
            tpdo_fd: TpdoLayout::FD,
            rpdo_classic: RpdoLayout::CLASSIC,
            rpdo_fd: RpdoLayout::FD,
            tpdo_timeout_us: 500,
            heartbeat_period_ms: 100,
            heartbeat_timeout_ms: 300,
            required_displacement_range_m: 1e-3,
            required_force_range_n: 365.0,
            emulated_bus: false,
            time_dilation: 1,
            listen_before_talk: true,
            amplifier_apply: AmplifierApply::Sync,
            amplifier_processing_us: 20,
            compute_allowance_us: 50,
            amplifier_rpdo_timeout_us: 2_000,
            cycle: CycleMode::Sync,
            probe_late_fraction: 0.25,
            probe_early_fraction: 0.25,
            probe_drift_tolerance_ppm: 1000.0,
            probe_lost_cycles: 3,
        }
    }
}

impl CanConfig {
    /// The TPDO COB-ID in force: the configured one or 0x180 + probe node id.
    pub fn effective_tpdo_cob_id(&self) -> u32 {
        self.tpdo_cob_id
            .map_or(0x180 + u32::from(self.probe_node_id), u32::from)
    }

    /// The RPDO COB-ID in force: the configured one or 0x200 + amplifier node id.
    pub fn effective_rpdo_cob_id(&self) -> u32 {
        self.rpdo_cob_id
            .map_or(0x200 + u32::from(self.amplifier_node_id), u32::from)
    }

    /// The TPDO layout selected by `fd`.
    pub fn tpdo_layout(&self) -> &TpdoLayout {
        if self.fd {
            &self.tpdo_fd
        } else {
            &self.tpdo_classic
        }
    }

    /// The RPDO layout selected by `fd`.
    pub fn rpdo_layout(&self) -> &RpdoLayout {
        if self.fd {
            &self.rpdo_fd
        } else {
            &self.rpdo_classic
        }
    }

    /// Data length of the SYNC frame: 1 with a counter, 0 without.
    pub fn sync_len_byte(&self) -> u8 {
        u8::from(self.sync_counter_overflow != 0)
    }

    /// The frames of one cycle as this config lays them out (every frame FD when `fd`).
    pub fn cycle_budget(&self) -> CycleBudget {
        let fd = self.fd;
        CycleBudget {
            rates: BitRates {
                nominal_bit_per_s: self.bitrate_bit_per_s,
                data_bit_per_s: fd.then_some(self.data_bitrate_bit_per_s),
            },
            sync: frame_bits(self.sync_len_byte(), fd),
            tpdo: frame_bits(self.tpdo_layout().len_byte, fd),
            rpdo: frame_bits(self.rpdo_layout().len_byte, fd),
            heartbeat: frame_bits(1, fd),
            heartbeat_period_s: f64::from(self.heartbeat_period_ms) * 1e-3,
        }
    }

    /// Checks the whole config; every problem found is reported, each naming its key.
    pub fn validate(&self) -> Result<(), ConfigErrors> {
        let mut errors = Vec::new();
        self.check_interface(&mut errors);
        self.check_bitrates(&mut errors);
        self.check_nodes_and_ids(&mut errors);
        self.check_layouts(&mut errors);
        // Timing checks use frame lengths, so they only make sense on a sane layout.
        if errors.is_empty() {
            self.check_timing(&mut errors);
        }
        if errors.is_empty() {
            Ok(())
        } else {
            Err(ConfigErrors(errors))
        }
    }
}

#[cfg(test)]
mod tests;

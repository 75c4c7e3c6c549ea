//! [`CanConfig`]: every id, node id, bit rate, scaling and byte offset of the protocol.
//!
//! It deserializes with serde (unknown keys are refused, missing keys take the defaults
//! documented in `PROTOCOL.md`) and [`CanConfig::validate`] checks it as a whole, naming
//! the offending key in each error. Validation allocates; it runs once at config load,
//! never in the control loop.

use core::fmt;

use serde::{Deserialize, Serialize};

use super::{
    CLASSIC_MAX_LEN_BYTE, FD_VALID_LEN_BYTE, MAX_STANDARD_ID, bus_load, fd_padded_len,
    is_valid_fd_len,
};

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
    pub cycle: bus_load::CycleMode,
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

/// Where the probe's TPDO puts each field.
///
/// Each displacement is a signed little-endian integer of `displacement_width_byte`
/// bytes counting `displacement_lsb_m`; the status byte holds the 4-bit counter in bits
/// 0..=3 and the status flags in bits 4..=6 (bit 7 reserved, zero). Bytes not covered by
/// a field are spare: zero when sent, ignored when received. A layout given in the
/// config must be complete (no per-field defaults, so a half-written table is refused).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TpdoLayout {
    /// Data length of the frame.
    pub len_byte: u8,
    /// Offset of the x (radial) and y (tangential) displacement.
    pub displacement_offset_byte: [u8; 2],
    /// Width of each displacement integer, 1..=4 bytes.
    pub displacement_width_byte: u8,
    /// Displacement per count.
    pub displacement_lsb_m: f64,
    /// Offset of the status/counter byte.
    pub status_offset_byte: u8,
}

/// Where the amplifier's RPDO puts each field.
///
/// Each force is a signed little-endian integer of `force_width_byte` bytes counting
/// `force_lsb_n`; the control byte holds the 4-bit counter in bits 0..=3 and the enable
/// bit in bit 4 (bits 5..=7 reserved, zero). Spare bytes as for [`TpdoLayout`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RpdoLayout {
    /// Data length of the frame.
    pub len_byte: u8,
    /// Offset of the x and y force command.
    pub force_offset_byte: [u8; 2],
    /// Width of each force integer, 1..=4 bytes.
    pub force_width_byte: u8,
    /// Force per count.
    pub force_lsb_n: f64,
    /// Offset of the control/counter byte.
    pub control_offset_byte: u8,
}

impl TpdoLayout {
    /// Classic: x i24 @0, y i24 @3, status @6, byte 7 spare; 1 nm, +/- 8.388607 mm.
    pub const CLASSIC: TpdoLayout = TpdoLayout {
        len_byte: 8,
        displacement_offset_byte: [0, 3],
        displacement_width_byte: 3,
        displacement_lsb_m: 1e-9,
        status_offset_byte: 6,
    };
    /// FD: x i32 @0, y i32 @4, status @8, bytes 9..=11 spare (FD pads 9 to 12);
    /// 1 nm, +/- 2.147 m.
    pub const FD: TpdoLayout = TpdoLayout {
        len_byte: 12,
        displacement_offset_byte: [0, 4],
        displacement_width_byte: 4,
        displacement_lsb_m: 1e-9,
        status_offset_byte: 8,
    };

    /// Largest displacement magnitude the layout carries without clipping.
    pub fn full_scale_m(&self) -> f64 {
        full_scale(self.displacement_width_byte, self.displacement_lsb_m)
    }
}

impl RpdoLayout {
    /// Classic: Fx i16 @0, Fy i16 @2, control @4; 0.02 N, +/- 655.34 N.
    pub const CLASSIC: RpdoLayout = RpdoLayout {
        len_byte: 5,
        force_offset_byte: [0, 2],
        force_width_byte: 2,
        force_lsb_n: 0.02,
        control_offset_byte: 4,
    };
    /// FD: Fx i32 @0, Fy i32 @4, control @8, bytes 9..=11 spare; 1 mN, +/- 2.1 MN.
    pub const FD: RpdoLayout = RpdoLayout {
        len_byte: 12,
        force_offset_byte: [0, 4],
        force_width_byte: 4,
        force_lsb_n: 0.001,
        control_offset_byte: 8,
    };

    /// Largest force magnitude the layout carries without clipping.
    pub fn full_scale_n(&self) -> f64 {
        full_scale(self.force_width_byte, self.force_lsb_n)
    }
}

/// `lsb` times the largest positive integer of `width_byte` bytes (two's complement).
fn full_scale(width_byte: u8, lsb: f64) -> f64 {
    let bits = u32::from(width_byte.clamp(1, 4)) * 8;
    let max_count = (1_i64 << (bits - 1)) - 1;
    max_count as f64 * lsb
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
            amplifier_apply: AmplifierApply::Sync,
            amplifier_processing_us: 20,
            compute_allowance_us: 50,
            amplifier_rpdo_timeout_us: 2_000,
            cycle: bus_load::CycleMode::Sync,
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

    fn check_interface(&self, errors: &mut Vec<ConfigError>) {
        let name = &self.interface;
        let bad_char = name.chars().any(|c| c == '/' || c.is_whitespace());
        if name.is_empty() || name.len() > MAX_INTERFACE_NAME_LEN || bad_char {
            push(
                errors,
                "interface",
                format!(
                    "{name:?} is not a network interface name (1..=15 characters, no '/' or spaces)"
                ),
            );
        }
    }

    fn check_bitrates(&self, errors: &mut Vec<ConfigError>) {
        let nominal = self.bitrate_bit_per_s;
        if nominal == 0 || nominal > MAX_NOMINAL_BITRATE_BIT_PER_S {
            push(
                errors,
                "bitrate_bit_per_s",
                format!("{nominal} is outside 1..=1000000 (ISO 11898 nominal bit rate)"),
            );
        }
        let data = self.data_bitrate_bit_per_s;
        if self.fd && (data < nominal || data > MAX_DATA_BITRATE_BIT_PER_S) {
            push(
                errors,
                "data_bitrate_bit_per_s",
                format!(
                    "{data} must lie between bitrate_bit_per_s ({nominal}) and {MAX_DATA_BITRATE_BIT_PER_S}"
                ),
            );
        }
        let load = self.max_bus_load_fraction;
        if !(load > 0.0 && load <= 1.0) {
            push(
                errors,
                "max_bus_load_fraction",
                format!("{load} is outside (0, 1] (0.5 means 50 %)"),
            );
        }
    }

    fn check_nodes_and_ids(&self, errors: &mut Vec<ConfigError>) {
        check_node_id(errors, "probe_node_id", self.probe_node_id);
        check_node_id(errors, "amplifier_node_id", self.amplifier_node_id);
        if self.probe_node_id == self.amplifier_node_id {
            push(
                errors,
                "amplifier_node_id",
                format!(
                    "{:#04x} is also probe_node_id: the two nodes need distinct ids",
                    self.amplifier_node_id
                ),
            );
        }
        let overflow = self.sync_counter_overflow;
        if overflow == 1 || overflow > MAX_SYNC_COUNTER_OVERFLOW {
            push(
                errors,
                "sync_counter_overflow",
                format!("{overflow} is neither 0 (no counter) nor 2..=240 (CiA 301 0x1019)"),
            );
        }
        self.check_cob_ids(errors);
    }

    /// Every COB-ID in force, with the key that sets it.
    pub fn cob_ids(&self) -> [(&'static str, u32); 8] {
        let probe = u32::from(self.probe_node_id);
        let amplifier = u32::from(self.amplifier_node_id);
        let emcy = u32::from(self.emcy_cob_id_base);
        let heartbeat = u32::from(self.heartbeat_cob_id_base);
        [
            ("nmt_cob_id", u32::from(self.nmt_cob_id)),
            ("sync_cob_id", u32::from(self.sync_cob_id)),
            ("tpdo_cob_id", self.effective_tpdo_cob_id()),
            ("rpdo_cob_id", self.effective_rpdo_cob_id()),
            ("emcy_cob_id_base (+ probe_node_id)", emcy + probe),
            ("emcy_cob_id_base (+ amplifier_node_id)", emcy + amplifier),
            ("heartbeat_cob_id_base (+ probe_node_id)", heartbeat + probe),
            (
                "heartbeat_cob_id_base (+ amplifier_node_id)",
                heartbeat + amplifier,
            ),
        ]
    }

    fn check_cob_ids(&self, errors: &mut Vec<ConfigError>) {
        let ids = self.cob_ids();
        for (i, &(key, id)) in ids.iter().enumerate() {
            if id > MAX_STANDARD_ID {
                push(
                    errors,
                    key,
                    format!("COB-ID {id:#x} does not fit in 11 bits (max 0x7ff)"),
                );
            }
            if let Some(&(other, _)) = ids[..i].iter().find(|&&(_, o)| o == id) {
                push(
                    errors,
                    key,
                    format!(
                        "COB-ID {id:#05x} is also used by {other}: every frame needs its own id"
                    ),
                );
            }
        }
    }

    fn check_layouts(&self, errors: &mut Vec<ConfigError>) {
        let required_m = self.required_displacement_range_m;
        let required_n = self.required_force_range_n;
        check_positive(errors, "required_displacement_range_m", required_m);
        check_positive(errors, "required_force_range_n", required_n);
        check_tpdo(
            errors,
            "tpdo_classic",
            &self.tpdo_classic,
            false,
            required_m,
        );
        check_tpdo(errors, "tpdo_fd", &self.tpdo_fd, true, required_m);
        check_rpdo(
            errors,
            "rpdo_classic",
            &self.rpdo_classic,
            false,
            required_n,
        );
        check_rpdo(errors, "rpdo_fd", &self.rpdo_fd, true, required_n);
    }

    fn check_timing(&self, errors: &mut Vec<ConfigError>) {
        let budget = bus_load::cycle_budget(self);
        let reply_us = budget.sync_then_tpdo_s() * 1e6;
        if self.cycle == bus_load::CycleMode::Sync && f64::from(self.tpdo_timeout_us) < reply_us {
            push(
                errors,
                "tpdo_timeout_us",
                format!(
                    "{} us is shorter than SYNC plus TPDO on the wire ({reply_us:.1} us worst case): every TPDO would be late",
                    self.tpdo_timeout_us
                ),
            );
        }
        for (key, us) in [
            ("amplifier_processing_us", self.amplifier_processing_us),
            ("compute_allowance_us", self.compute_allowance_us),
        ] {
            if us > MAX_NODE_TIME_US {
                push(
                    errors,
                    key,
                    format!(
                        "{us} us is beyond {MAX_NODE_TIME_US} us: no usable amplifier or daemon takes that long"
                    ),
                );
            }
        }
        self.check_probe_cycle(errors);
        if self.heartbeat_period_ms == 0 {
            push(
                errors,
                "heartbeat_period_ms",
                "0 disables heartbeats, but the daemon monitors them".to_owned(),
            );
        }
        if self.heartbeat_timeout_ms <= self.heartbeat_period_ms {
            push(
                errors,
                "heartbeat_timeout_ms",
                format!(
                    "{} ms must exceed heartbeat_period_ms ({} ms), or every heartbeat is late",
                    self.heartbeat_timeout_ms, self.heartbeat_period_ms
                ),
            );
        }
    }
}

impl CanConfig {
    fn check_probe_cycle(&self, errors: &mut Vec<ConfigError>) {
        if self.time_dilation == 0 || self.time_dilation > MAX_TIME_DILATION {
            push(
                errors,
                "time_dilation",
                format!(
                    "{} is outside 1..={MAX_TIME_DILATION} (1 = real time)",
                    self.time_dilation
                ),
            );
        } else if self.time_dilation > 1 && !self.emulated_bus {
            push(
                errors,
                "time_dilation",
                format!(
                    "{} slows the CAN clocks down, which only a bus inside a software-emulated machine may do: set emulated_bus = true, or 1 on a real bus",
                    self.time_dilation
                ),
            );
        }
        let (late, early) = (self.probe_late_fraction, self.probe_early_fraction);
        for (key, f) in [
            ("probe_late_fraction", late),
            ("probe_early_fraction", early),
        ] {
            if !(f > 0.0 && f < 1.0) {
                push(
                    errors,
                    key,
                    format!("{f} is outside (0, 1) (a fraction of the loop period)"),
                );
            }
        }
        if late + early >= 1.0 {
            push(
                errors,
                "probe_early_fraction",
                format!(
                    "probe_late_fraction + probe_early_fraction = {} must stay below 1, or the windows of two cycles overlap",
                    late + early
                ),
            );
        }
        let ppm = self.probe_drift_tolerance_ppm;
        if !(ppm > 0.0 && ppm <= 100_000.0) {
            push(
                errors,
                "probe_drift_tolerance_ppm",
                format!("{ppm} is outside (0, 100000] ppm"),
            );
        }
        if self.probe_lost_cycles == 0 || self.probe_lost_cycles > 1000 {
            push(
                errors,
                "probe_lost_cycles",
                format!("{} is outside 1..=1000 cycles", self.probe_lost_cycles),
            );
        }
        if self.cycle == bus_load::CycleMode::Probe
            && self.amplifier_apply != AmplifierApply::Arrival
        {
            push(
                errors,
                "amplifier_apply",
                "\"sync\" needs a SYNC to latch at, and a probe-timed cycle (cycle = \"probe\") sends none: use \"arrival\"".to_owned(),
            );
        }
    }
}

fn check_node_id(errors: &mut Vec<ConfigError>, key: &'static str, id: u8) {
    if id == 0 || id > MAX_NODE_ID {
        push(
            errors,
            key,
            format!("{id:#04x} is not a CANopen node id (1..=127)"),
        );
    }
}

fn check_positive(errors: &mut Vec<ConfigError>, key: &'static str, value: f64) {
    if !(value.is_finite() && value > 0.0) {
        push(
            errors,
            key,
            format!("{value} must be a finite number above 0"),
        );
    }
}

/// One integer or flag field of a PDO layout, for the overlap and bounds checks.
struct Field {
    key: &'static str,
    offset_byte: u8,
    width_byte: u8,
}

/// The checks TPDO and RPDO layouts share: frame length, widths, bounds, overlap.
fn check_pdo_geometry(
    errors: &mut Vec<ConfigError>,
    table: &str,
    len_byte: u8,
    fd: bool,
    fields: &[Field; 3],
) {
    check_pdo_len(errors, table, len_byte, fd);
    for (i, field) in fields.iter().enumerate() {
        let end = u16::from(field.offset_byte) + u16::from(field.width_byte);
        if end > u16::from(len_byte) {
            push(
                errors,
                format!("{table}.{}", field.key),
                format!(
                    "the field at byte {} ({} bytes wide) ends at byte {end}, past len_byte = {len_byte}",
                    field.offset_byte, field.width_byte
                ),
            );
        }
        if let Some(other) = fields[..i].iter().find(|o| overlaps(o, field)) {
            push(
                errors,
                format!("{table}.{}", field.key),
                format!("the field overlaps {table}.{}", other.key),
            );
        }
    }
}

fn check_pdo_len(errors: &mut Vec<ConfigError>, table: &str, len_byte: u8, fd: bool) {
    let ok = if fd {
        is_valid_fd_len(len_byte)
    } else {
        len_byte <= CLASSIC_MAX_LEN_BYTE
    };
    if !ok {
        let allowed = if fd {
            format!(
                "a CAN FD length {FD_VALID_LEN_BYTE:?}; use {}",
                fd_padded_len(len_byte)
            )
        } else {
            "at most 8 on a classic bus".to_owned()
        };
        push(
            errors,
            format!("{table}.len_byte"),
            format!("{len_byte} is not {allowed}"),
        );
    }
}

fn overlaps(a: &Field, b: &Field) -> bool {
    let (a0, b0) = (u16::from(a.offset_byte), u16::from(b.offset_byte));
    a0 < b0 + u16::from(b.width_byte) && b0 < a0 + u16::from(a.width_byte)
}

fn check_width(errors: &mut Vec<ConfigError>, key: String, width_byte: u8) {
    if !(1..=4).contains(&width_byte) {
        push(
            errors,
            key,
            format!("{width_byte} bytes: an axis value is 1..=4 bytes wide"),
        );
    }
}

fn check_scale(
    errors: &mut Vec<ConfigError>,
    table: &str,
    lsb_key: &str,
    lsb: f64,
    full_scale: f64,
    required: f64,
    unit: &str,
) {
    let key = format!("{table}.{lsb_key}");
    if !(lsb.is_finite() && lsb > 0.0) {
        push(
            errors,
            key,
            format!("{lsb} must be a finite number above 0"),
        );
    } else if full_scale < required {
        push(
            errors,
            key,
            format!(
                "full scale is +/- {full_scale} {unit}, less than the required +/- {required} {unit}: use a wider field or a coarser lsb"
            ),
        );
    }
}

fn check_tpdo(
    errors: &mut Vec<ConfigError>,
    table: &str,
    layout: &TpdoLayout,
    fd: bool,
    required_m: f64,
) {
    let width = layout.displacement_width_byte;
    check_width(errors, format!("{table}.displacement_width_byte"), width);
    let fields = [
        Field {
            key: "displacement_offset_byte[0]",
            offset_byte: layout.displacement_offset_byte[0],
            width_byte: width,
        },
        Field {
            key: "displacement_offset_byte[1]",
            offset_byte: layout.displacement_offset_byte[1],
            width_byte: width,
        },
        Field {
            key: "status_offset_byte",
            offset_byte: layout.status_offset_byte,
            width_byte: 1,
        },
    ];
    check_pdo_geometry(errors, table, layout.len_byte, fd, &fields);
    let lsb = layout.displacement_lsb_m;
    let full_scale = layout.full_scale_m();
    check_scale(
        errors,
        table,
        "displacement_lsb_m",
        lsb,
        full_scale,
        required_m,
        "m",
    );
}

fn check_rpdo(
    errors: &mut Vec<ConfigError>,
    table: &str,
    layout: &RpdoLayout,
    fd: bool,
    required_n: f64,
) {
    let width = layout.force_width_byte;
    check_width(errors, format!("{table}.force_width_byte"), width);
    let fields = [
        Field {
            key: "force_offset_byte[0]",
            offset_byte: layout.force_offset_byte[0],
            width_byte: width,
        },
        Field {
            key: "force_offset_byte[1]",
            offset_byte: layout.force_offset_byte[1],
            width_byte: width,
        },
        Field {
            key: "control_offset_byte",
            offset_byte: layout.control_offset_byte,
            width_byte: 1,
        },
    ];
    check_pdo_geometry(errors, table, layout.len_byte, fd, &fields);
    let lsb = layout.force_lsb_n;
    let full_scale = layout.full_scale_n();
    check_scale(
        errors,
        table,
        "force_lsb_n",
        lsb,
        full_scale,
        required_n,
        "N",
    );
}

fn push(errors: &mut Vec<ConfigError>, key: impl Into<String>, problem: String) {
    errors.push(ConfigError {
        key: key.into(),
        problem,
    });
}

/// One problem in a [`CanConfig`], with the key (relative to the CAN table) it concerns.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigError {
    /// Key path inside the CAN config, e.g. `tpdo_classic.len_byte`.
    pub key: String,
    /// What is wrong with its value, and what would be right.
    pub problem: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "`{}`: {}", self.key, self.problem)
    }
}

/// Every problem [`CanConfig::validate`] found (never empty).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigErrors(pub Vec<ConfigError>);

impl ConfigErrors {
    /// Whether some error concerns `key` (exact match).
    pub fn names_key(&self, key: &str) -> bool {
        self.0.iter().any(|e| e.key == key)
    }
}

impl fmt::Display for ConfigErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "invalid CAN config:")?;
        for error in &self.0 {
            write!(f, "\n  {error}")?;
        }
        Ok(())
    }
}

impl std::error::Error for ConfigErrors {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        CanConfig::default().validate().expect("default config");
        let fd = CanConfig {
            fd: true,
            ..CanConfig::default()
        };
        fd.validate().expect("default FD config");
    }

    #[test]
    fn default_pdo_ids_follow_the_node_ids() {
        let config = CanConfig {
            probe_node_id: 0x11,
            amplifier_node_id: 0x22,
            ..CanConfig::default()
        };
        assert_eq!(config.effective_tpdo_cob_id(), 0x191);
        assert_eq!(config.effective_rpdo_cob_id(), 0x222);
    }

    #[test]
    fn full_scales_cover_the_requirements() {
        assert!((TpdoLayout::CLASSIC.full_scale_m() - 8.388_607e-3).abs() < 1e-12);
        assert!((RpdoLayout::CLASSIC.full_scale_n() - 655.34).abs() < 1e-9);
        assert!(RpdoLayout::FD.full_scale_n() > 2.1e6);
    }

    #[test]
    fn node_id_zero_is_named() {
        let config = CanConfig {
            probe_node_id: 0,
            ..CanConfig::default()
        };
        let errors = config.validate().unwrap_err();
        assert!(errors.names_key("probe_node_id"), "{errors}");
    }

    #[test]
    fn colliding_ids_are_named() {
        let config = CanConfig {
            tpdo_cob_id: Some(0x080),
            ..CanConfig::default()
        };
        let errors = config.validate().unwrap_err();
        assert!(errors.names_key("tpdo_cob_id"), "{errors}");
    }

    #[test]
    fn overlapping_fields_are_named() {
        let config = CanConfig {
            tpdo_classic: TpdoLayout {
                status_offset_byte: 5,
                ..TpdoLayout::CLASSIC
            },
            ..CanConfig::default()
        };
        let errors = config.validate().unwrap_err();
        assert!(
            errors.names_key("tpdo_classic.status_offset_byte"),
            "{errors}"
        );
    }

    #[test]
    fn too_fine_a_force_lsb_is_named() {
        let config = CanConfig {
            rpdo_classic: RpdoLayout {
                force_lsb_n: 0.01,
                ..RpdoLayout::CLASSIC
            },
            ..CanConfig::default()
        };
        let errors = config.validate().unwrap_err();
        assert!(errors.names_key("rpdo_classic.force_lsb_n"), "{errors}");
        assert!(errors.to_string().contains("327.67"), "{errors}");
    }

    #[test]
    fn short_tpdo_timeout_is_named() {
        let config = CanConfig {
            tpdo_timeout_us: 100,
            ..CanConfig::default()
        };
        let errors = config.validate().unwrap_err();
        assert!(errors.names_key("tpdo_timeout_us"), "{errors}");
    }
}

//! The frames on the wire: worst-case frame lengths with bit stuffing, and the bus time of one
//! control cycle (SYNC + TPDO + RPDO, plus the two nodes' heartbeats amortized).
//!
//! # Formulas
//!
//! **Classic CAN** (ISO 11898-1; Davis, Burns, Bril, Lukkien, "Controller Area Network
//! (CAN) schedulability analysis: Refuted, revisited and revised", Real-Time Systems
//! 35(3), 2007, eq. 2): a data frame with `n` bytes is `g + 8n + 13` bits without
//! stuffing, with `g` = 34 stuffable header bits for an 11-bit id (54 for 29 bits), the
//! 13 being CRC delimiter, ACK slot and delimiter, 7-bit EOF and the 3-bit intermission
//! (interframe space). Stuffing covers the `g + 8n` bits from SOF to the end of the CRC;
//! after the first five equal bits every fourth bit can force one more, so at worst
//! `floor((g + 8n - 1) / 4)` stuff bits. For an 11-bit id: `47 + 8n + floor((34 + 8n - 1) / 4)`,
//! which is 135 bits for 8 bytes, **including** the interframe space (47 already counts it).
//!
//! **CAN FD** (ISO 11898-1:2015 field list as in Linux `include/linux/can/length.h`;
//! stuffing rules as summarised by Vector's CAN FD e-learning and the ISO text):
//! - arbitration phase at the nominal rate: SOF, 11-bit id, RRS, IDE, FDF, res, BRS =
//!   17 bits (36 with a 29-bit id);
//! - data phase at the data rate: ESI, 4-bit DLC, `8n` data bits (`n` padded up to the
//!   next DLC step), the 4-bit stuff count (3-bit Gray code + parity), the CRC of 17
//!   bits (`n` <= 16) or 21 bits, and the fixed stuff bits of the CRC field: one before
//!   the stuff count and one after every 4 bits, `ceil((4 + CRC) / 4)` = 6 or 7;
//! - dynamic stuffing covers SOF to the end of the data: at worst
//!   `floor((17 + 5 + 8n - 1) / 4)` bits; of those at most `floor((17 - 1) / 4)` = 4 fall
//!   in the arbitration phase. They are counted at the nominal rate and the rest at the
//!   data rate, which bounds the time from above;
//! - back at the nominal rate: CRC delimiter (the switch happens at its sample point:
//!   counted as nominal, an upper bound), ACK slot, ACK delimiter, 7-bit EOF, 3-bit
//!   intermission = 13 bits.
//!
//! Every frame this codec builds is counted with bit-rate switching when `fd` is set.

use core::fmt;

use super::{CLASSIC_MAX_LEN_BYTE, fd_padded_len};

/// Bits after the CRC of any frame: CRC delimiter, ACK slot, ACK delimiter, EOF (7),
/// intermission (3).
const TAIL_BITS: u32 = 1 + 1 + 1 + 7 + 3;

/// Stuffable header bits of a classic frame before the data (SOF..DLC) plus the 15-bit
/// CRC, 11-bit id: the `g` of Davis et al.
const CLASSIC_STUFFABLE_STANDARD_BITS: u32 = 34;

/// The same with a 29-bit id.
const CLASSIC_STUFFABLE_EXTENDED_BITS: u32 = 54;

/// Arbitration phase of an FD frame, 11-bit id: SOF, id, RRS, IDE, FDF, res, BRS.
const FD_ARBITRATION_STANDARD_BITS: u32 = 17;

/// The same with a 29-bit id: SOF, id A, SRR, IDE, id B, RRS, FDF, res, BRS.
const FD_ARBITRATION_EXTENDED_BITS: u32 = 36;

/// ESI and DLC, the dynamically stuffed data-phase bits before the data.
const FD_DATA_HEADER_BITS: u32 = 1 + 4;

/// The stuff count field: 3-bit Gray-coded count plus parity.
const FD_STUFF_COUNT_BITS: u32 = 4;

/// Heartbeats counted per heartbeat period: the probe's and the amplifier's.
const HEARTBEAT_PRODUCERS: f64 = 2.0;

/// What starts a control cycle on the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CycleMode {
    /// The daemon's SYNC: SYNC + TPDO + RPDO per cycle, the probe samples at the SYNC.
    #[default]
    Sync,
    /// The probe's own clock: TPDO + RPDO per cycle, no SYNC.
    Probe,
}

impl CycleMode {
    /// Both modes.
    pub const ALL: [CycleMode; 2] = [CycleMode::Sync, CycleMode::Probe];

    /// "sync" or "probe", as in the configuration.
    pub fn as_str(self) -> &'static str {
        match self {
            CycleMode::Sync => "sync",
            CycleMode::Probe => "probe",
        }
    }

    /// The frames of one cycle, in words.
    pub fn frames(self) -> &'static str {
        match self {
            CycleMode::Sync => "SYNC + TPDO + RPDO",
            CycleMode::Probe => "TPDO + RPDO",
        }
    }
}

/// Worst-case length of one frame, split by the bit rate each part runs at.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameBits {
    /// Bits at the nominal (arbitration) rate; all of a classic frame.
    pub nominal_bits: u32,
    /// Bits at the data-phase rate (CAN FD with bit-rate switch); 0 for classic.
    pub data_bits: u32,
}

impl FrameBits {
    /// Total bit count, both phases.
    pub fn total_bits(&self) -> u32 {
        self.nominal_bits + self.data_bits
    }

    /// Time on the wire, seconds.
    pub fn duration_s(&self, nominal_bit_per_s: f64, data_bit_per_s: f64) -> f64 {
        let data = if self.data_bits == 0 {
            0.0
        } else {
            f64::from(self.data_bits) / data_bit_per_s
        };
        f64::from(self.nominal_bits) / nominal_bit_per_s + data
    }
}

/// Worst-case bits of a classic data frame of `data_len_byte` bytes (above 8 counts as
/// 8, as a DLC of 9..=15 does), including stuff bits and the 3-bit interframe space.
pub fn classic_frame_bits(data_len_byte: u8, extended_id: bool) -> u32 {
    let data_bits = 8 * u32::from(data_len_byte.min(CLASSIC_MAX_LEN_BYTE));
    let stuffable = if extended_id {
        CLASSIC_STUFFABLE_EXTENDED_BITS
    } else {
        CLASSIC_STUFFABLE_STANDARD_BITS
    } + data_bits;
    stuffable + TAIL_BITS + (stuffable - 1) / 4
}

/// Worst-case bits of a CAN FD data frame with bit-rate switch carrying
/// `data_len_byte` bytes (padded to the next DLC step), split by phase.
pub fn fd_frame_bits(data_len_byte: u8, extended_id: bool) -> FrameBits {
    let padded = u32::from(fd_padded_len(data_len_byte));
    let arbitration = if extended_id {
        FD_ARBITRATION_EXTENDED_BITS
    } else {
        FD_ARBITRATION_STANDARD_BITS
    };
    let dynamic_data = FD_DATA_HEADER_BITS + 8 * padded;
    let dynamic_stuff = (arbitration + dynamic_data - 1) / 4;
    let arbitration_stuff = (arbitration - 1) / 4;
    let crc = if padded <= 16 { 17 } else { 21 };
    let fixed_stuff = (FD_STUFF_COUNT_BITS + crc).div_ceil(4);
    FrameBits {
        nominal_bits: arbitration + arbitration_stuff + TAIL_BITS,
        data_bits: dynamic_data
            + (dynamic_stuff - arbitration_stuff)
            + FD_STUFF_COUNT_BITS
            + crc
            + fixed_stuff,
    }
}

/// Worst-case bits of an 11-bit-id frame in the given format.
pub fn frame_bits(data_len_byte: u8, fd: bool) -> FrameBits {
    if fd {
        fd_frame_bits(data_len_byte, false)
    } else {
        FrameBits {
            nominal_bits: classic_frame_bits(data_len_byte, false),
            data_bits: 0,
        }
    }
}

/// The bit rates of a bus, printable as "1 Mbit/s" or "1 Mbit/s nominal / 5 Mbit/s data".
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BitRates {
    /// Nominal (arbitration) bit rate.
    pub nominal_bit_per_s: u32,
    /// Data-phase bit rate, for a CAN FD bus.
    pub data_bit_per_s: Option<u32>,
}

impl fmt::Display for BitRates {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.data_bit_per_s {
            None => write_rate(f, self.nominal_bit_per_s),
            Some(data) => {
                write_rate(f, self.nominal_bit_per_s)?;
                f.write_str(" nominal / ")?;
                write_rate(f, data)?;
                f.write_str(" data")
            }
        }
    }
}

fn write_rate(f: &mut fmt::Formatter<'_>, bit_per_s: u32) -> fmt::Result {
    let rate = f64::from(bit_per_s);
    if bit_per_s >= 1_000_000 {
        write!(f, "{} Mbit/s", rate / 1e6)
    } else if bit_per_s >= 1_000 {
        write!(f, "{} kbit/s", rate / 1e3)
    } else {
        write!(f, "{bit_per_s} bit/s")
    }
}

/// The frames of one control cycle and of the heartbeats, with the rates they run at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleBudget {
    /// The bus's bit rates.
    pub rates: BitRates,
    /// SYNC (daemon), once per cycle.
    pub sync: FrameBits,
    /// TPDO (probe), once per cycle.
    pub tpdo: FrameBits,
    /// RPDO (daemon), once per cycle.
    pub rpdo: FrameBits,
    /// One heartbeat; each of the two nodes sends one per `heartbeat_period_s`.
    pub heartbeat: FrameBits,
    /// Heartbeat producer time; 0 means no heartbeats (CiA 301).
    pub heartbeat_period_s: f64,
}

impl CycleBudget {
    /// The time of `bits` on the wire at this budget's rates, s.
    pub(crate) fn duration_s(&self, bits: FrameBits) -> f64 {
        let nominal = f64::from(self.rates.nominal_bit_per_s);
        let data = self.rates.data_bit_per_s.map_or(nominal, f64::from);
        bits.duration_s(nominal, data)
    }

    /// Bus time of one TPDO, seconds.
    pub fn tpdo_s(&self) -> f64 {
        self.duration_s(self.tpdo)
    }

    /// Bus time of one RPDO, seconds.
    pub fn rpdo_s(&self) -> f64 {
        self.duration_s(self.rpdo)
    }

    /// Bus time of SYNC + TPDO + RPDO, seconds.
    pub fn cycle_time_s(&self) -> f64 {
        self.cycle_time_in_s(CycleMode::Sync)
    }

    /// Bus time of one cycle in `mode`: SYNC + TPDO + RPDO, or TPDO + RPDO, seconds.
    pub fn cycle_time_in_s(&self, mode: CycleMode) -> f64 {
        let sync = match mode {
            CycleMode::Sync => self.duration_s(self.sync),
            CycleMode::Probe => 0.0,
        };
        sync + self.duration_s(self.tpdo) + self.duration_s(self.rpdo)
    }

    /// Bus time from the start of SYNC to the end of the TPDO: the least TPDO timeout.
    pub fn sync_then_tpdo_s(&self) -> f64 {
        self.duration_s(self.sync) + self.duration_s(self.tpdo)
    }

    /// Share of the bus the heartbeats take, whatever the loop rate.
    pub fn heartbeat_load_fraction(&self) -> f64 {
        if self.heartbeat_period_s > 0.0 {
            HEARTBEAT_PRODUCERS * self.duration_s(self.heartbeat) / self.heartbeat_period_s
        } else {
            0.0
        }
    }

    /// Bus load at `loop_rate_hz` cycles per second (1.0 = the bus is always busy).
    pub fn load_fraction(&self, loop_rate_hz: f64) -> f64 {
        self.load_fraction_in(CycleMode::Sync, loop_rate_hz)
    }

    /// Bus load at `loop_rate_hz` cycles of `mode` per second, heartbeats included.
    pub fn load_fraction_in(&self, mode: CycleMode, loop_rate_hz: f64) -> f64 {
        loop_rate_hz * self.cycle_time_in_s(mode) + self.heartbeat_load_fraction()
    }

    /// The highest loop rate whose load stays within `max_load_fraction` (0 when even
    /// the heartbeats exceed it).
    pub fn max_loop_rate_hz(&self, max_load_fraction: f64) -> f64 {
        self.max_loop_rate_hz_in(CycleMode::Sync, max_load_fraction)
    }

    /// The same for cycles of `mode`.
    pub fn max_loop_rate_hz_in(&self, mode: CycleMode, max_load_fraction: f64) -> f64 {
        ((max_load_fraction - self.heartbeat_load_fraction()) / self.cycle_time_in_s(mode)).max(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classic_lengths_match_the_hand_computed_ones() {
        // 47 + 8n + floor((34 + 8n - 1) / 4)
        assert_eq!(classic_frame_bits(0, false), 47 + 8);
        assert_eq!(classic_frame_bits(1, false), 55 + 10);
        assert_eq!(classic_frame_bits(5, false), 87 + 18);
        assert_eq!(classic_frame_bits(8, false), 111 + 24);
        assert_eq!(
            classic_frame_bits(15, false),
            135,
            "DLC 9..=15 carries 8 bytes"
        );
        // 67 + 8n + floor((54 + 8n - 1) / 4)
        assert_eq!(classic_frame_bits(8, true), 131 + 29);
    }

    #[test]
    fn fd_lengths_match_the_hand_computed_ones() {
        // 12 bytes: nominal 17 + 4 stuff + 13 = 34;
        // data 5 + 96 + (floor(117/4) - 4 = 25) + 4 + 17 + 6 = 153.
        assert_eq!(
            fd_frame_bits(12, false),
            FrameBits {
                nominal_bits: 34,
                data_bits: 153
            }
        );
        // 9 bytes are padded to 12.
        assert_eq!(fd_frame_bits(9, false), fd_frame_bits(12, false));
        // 64 bytes: data 5 + 512 + (floor(533/4) - 4 = 129) + 4 + 21 + 7 = 678.
        assert_eq!(fd_frame_bits(64, false).data_bits, 678);
        // SYNC without data: data 5 + (floor(21/4) - 4 = 1) + 4 + 17 + 6 = 33.
        assert_eq!(fd_frame_bits(0, false).data_bits, 33);
        // 29-bit id: nominal 36 + 8 stuff + 13 = 57.
        assert_eq!(fd_frame_bits(0, true).nominal_bits, 57);
    }

    #[test]
    fn rates_print_in_their_unit() {
        let classic = BitRates {
            nominal_bit_per_s: 1_000_000,
            data_bit_per_s: None,
        };
        assert_eq!(classic.to_string(), "1 Mbit/s");
        let fd = BitRates {
            nominal_bit_per_s: 500_000,
            data_bit_per_s: Some(2_000_000),
        };
        assert_eq!(fd.to_string(), "500 kbit/s nominal / 2 Mbit/s data");
    }
}

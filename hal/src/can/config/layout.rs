//! The byte layouts of the TPDO (probe sample) and the RPDO (force command), classic and FD.

use serde::{Deserialize, Serialize};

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

//! Where the fields sit in the frames: the status and control bits, the fixed frame
//! lengths, and the PDOs' geometry (offsets, widths, LSB) resolved from a validated layout,
//! with the fixed-point conversion of the axis values.

use super::super::config::{RpdoLayout, TpdoLayout};

/// Bits 0..=3 of the PDO status/control byte: the rolling counter.
pub(super) const COUNTER_MASK: u8 = 0x0F;
/// TPDO status byte: x (radial) displacement out of the probe's range.
pub(super) const STATUS_RANGE_ERROR_X: u8 = 1 << 4;
/// TPDO status byte: y (tangential) displacement out of the probe's range.
pub(super) const STATUS_RANGE_ERROR_Y: u8 = 1 << 5;
/// TPDO status byte: the probe reports a sensor fault; its values are not to be used.
pub(super) const STATUS_SENSOR_FAULT: u8 = 1 << 6;
/// TPDO status byte: bits that must be zero.
pub(super) const STATUS_RESERVED: u8 = 1 << 7;
/// RPDO control byte: the amplifier may drive the actuator (else it outputs zero).
pub(super) const CONTROL_ENABLE: u8 = 1 << 4;
/// RPDO control byte: bits that must be zero.
pub(super) const CONTROL_RESERVED: u8 = 0xE0;
/// NMT command frames carry [command specifier, node id].
pub(super) const NMT_LEN_BYTE: u8 = 2;
/// Heartbeat frames carry the NMT state.
pub(super) const HEARTBEAT_LEN_BYTE: u8 = 1;
/// EMCY frames carry error code (u16 LE), error register, 5 manufacturer bytes.
pub(super) const EMCY_LEN_BYTE: u8 = 8;

/// Where a PDO's fields sit, resolved from a validated layout.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct PdoGeometry {
    pub(super) len: u8,
    pub(super) value_offset: [usize; 2],
    pub(super) value_width: usize,
    pub(super) lsb: f64,
    pub(super) flags_offset: usize,
}

impl PdoGeometry {
    pub(super) fn tpdo(layout: &TpdoLayout) -> Self {
        PdoGeometry {
            len: layout.len_byte,
            value_offset: layout.displacement_offset_byte.map(usize::from),
            value_width: usize::from(layout.displacement_width_byte),
            lsb: layout.displacement_lsb_m,
            flags_offset: usize::from(layout.status_offset_byte),
        }
    }

    pub(super) fn rpdo(layout: &RpdoLayout) -> Self {
        PdoGeometry {
            len: layout.len_byte,
            value_offset: layout.force_offset_byte.map(usize::from),
            value_width: usize::from(layout.force_width_byte),
            lsb: layout.force_lsb_n,
            flags_offset: usize::from(layout.control_offset_byte),
        }
    }

    /// Quantizes both axis values into `data`; returns which were clipped.
    pub(super) fn write_values(&self, data: &mut [u8], values: [f64; 2]) -> [bool; 2] {
        let mut saturated = [false; 2];
        for axis in 0..2 {
            let (count, clipped) = quantize(values[axis], self.lsb, self.value_width);
            write_count(data, self.value_offset[axis], self.value_width, count);
            saturated[axis] = clipped;
        }
        saturated
    }

    /// Both axis values of `payload`, in physical units.
    pub(super) fn read_values(&self, payload: &[u8]) -> [f64; 2] {
        self.value_offset
            .map(|offset| f64::from(read_count(payload, offset, self.value_width)) * self.lsb)
    }

    pub(super) fn flags(&self, payload: &[u8]) -> u8 {
        payload.get(self.flags_offset).copied().unwrap_or(0)
    }
}

/// The largest count a signed `width_byte`-byte integer holds (1..=4 bytes).
pub(super) fn max_count(width_byte: usize) -> i64 {
    let bits = 8 * width_byte.clamp(1, 4) as u32;
    (1_i64 << (bits - 1)) - 1
}

/// `value / lsb` rounded to the nearest count, clipped to the integer's range; the flag
/// tells whether it was clipped. NaN must be rejected before (it would map to 0).
fn quantize(value: f64, lsb: f64, width_byte: usize) -> (i32, bool) {
    let max = max_count(width_byte);
    let min = -max - 1;
    let counts = (value / lsb).round();
    if counts > max as f64 {
        (max as i32, true)
    } else if counts < min as f64 {
        (min as i32, true)
    } else {
        // In range, so the conversion is exact.
        (counts as i32, false)
    }
}

/// Writes the low `width_byte` bytes of `count`, little endian, at `offset`.
fn write_count(data: &mut [u8], offset: usize, width_byte: usize, count: i32) {
    let bytes = count.to_le_bytes();
    if let (Some(dst), Some(src)) = (
        data.get_mut(offset..offset + width_byte),
        bytes.get(..width_byte),
    ) {
        dst.copy_from_slice(src);
    }
}

/// Reads a signed little-endian integer of `width_byte` (1..=4) bytes at `offset`,
/// sign-extended; 0 if the bytes are not there (the length check comes first).
fn read_count(payload: &[u8], offset: usize, width_byte: usize) -> i32 {
    let Some(bytes) = payload.get(offset..offset + width_byte) else {
        return 0;
    };
    if !(1..=4).contains(&width_byte) {
        return 0;
    }
    let mut le = [0_u8; 4];
    le[..width_byte].copy_from_slice(bytes);
    let shift = 32 - 8 * width_byte as u32;
    (i32::from_le_bytes(le) << shift) >> shift
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn read_count_sign_extends_every_width() {
        assert_eq!(read_count(&[0xFF], 0, 1), -1);
        assert_eq!(read_count(&[0x7F], 0, 1), 127);
        assert_eq!(read_count(&[0x00, 0x80], 0, 2), -32768);
        assert_eq!(read_count(&[0xFF, 0xFF, 0x7F], 0, 3), 8_388_607);
        assert_eq!(read_count(&[0x00, 0x00, 0x80], 0, 3), -8_388_608);
        assert_eq!(read_count(&[0, 0, 0, 0x80], 0, 4), i32::MIN);
        assert_eq!(read_count(&[1, 2], 1, 2), 0, "past the end reads 0");
    }

    #[test]
    fn quantize_rounds_and_clips() {
        assert_eq!(quantize(1.004e-9, 1e-9, 3), (1, false));
        assert_eq!(quantize(-2.6e-9, 1e-9, 3), (-3, false));
        assert_eq!(quantize(1.0, 1e-9, 3), (8_388_607, true));
        assert_eq!(quantize(f64::NEG_INFINITY, 1e-9, 3), (-8_388_608, true));
        assert_eq!(quantize(1e300, 1.0, 4), (i32::MAX, true));
    }
}

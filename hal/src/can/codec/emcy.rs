//! The emergency message (EMCY) and what its codes mean (CiA 301).

use core::fmt;

/// An emergency message (CiA 301, 7.2.7.3.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Emcy {
    /// Emergency error code; its high byte is the error class (see [`Emcy::meaning`]).
    pub error_code: u16,
    /// The node's error register (object 0x1001); see [`Emcy::error_register_flags`].
    pub error_register: u8,
    /// Manufacturer-specific error data.
    pub manufacturer: [u8; 5],
}

/// Names of the error register bits 0..=7 (CiA 301, object 0x1001).
const ERROR_REGISTER_BITS: [&str; 8] = [
    "generic error",
    "current",
    "voltage",
    "temperature",
    "communication error",
    "device profile specific",
    "reserved",
    "manufacturer specific",
];

impl Emcy {
    /// Whether this EMCY says the node's errors are cleared (error code 0x00xx).
    pub fn is_error_reset(&self) -> bool {
        self.error_code & 0xFF00 == 0
    }

    /// Human-readable meaning of the error code per the CiA 301 table of emergency
    /// error codes: the specific code where the standard names it, else its class.
    pub fn meaning(&self) -> &'static str {
        emcy_code_meaning(self.error_code)
    }

    /// Names of the bits set in the error register, bit 0 first.
    pub fn error_register_flags(&self) -> impl Iterator<Item = &'static str> + '_ {
        ERROR_REGISTER_BITS
            .iter()
            .enumerate()
            .filter(|&(bit, _)| self.error_register & (1 << bit) != 0)
            .map(|(_, &name)| name)
    }
}

impl fmt::Display for Emcy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "error code {:#06x} ({}), error register {:#04x}",
            self.error_code,
            self.meaning(),
            self.error_register
        )?;
        for (i, flag) in self.error_register_flags().enumerate() {
            f.write_str(if i == 0 { " (" } else { ", " })?;
            f.write_str(flag)?;
        }
        if self.error_register != 0 {
            f.write_str(")")?;
        }
        write!(f, ", manufacturer data {:02x?}", self.manufacturer)
    }
}

/// The meaning of a CiA 301 emergency error code: the specific code where the standard
/// names one (communication and protocol errors), else the class of its high byte or
/// high nibble.
pub fn emcy_code_meaning(code: u16) -> &'static str {
    emcy_specific_meaning(code)
        .or_else(|| emcy_subclass_meaning(code >> 8))
        .unwrap_or_else(|| emcy_class_meaning(code >> 12))
}

fn emcy_specific_meaning(code: u16) -> Option<&'static str> {
    Some(match code {
        0x8110 => "CAN overrun (objects lost)",
        0x8120 => "CAN in error passive mode",
        0x8130 => "life guard error or heartbeat error",
        0x8140 => "recovered from bus off",
        0x8150 => "CAN-ID collision",
        0x8210 => "PDO not processed due to length error",
        0x8220 => "PDO length exceeded",
        0x8230 => "DAM MPDO not processed, destination object not available",
        0x8240 => "unexpected SYNC data length",
        0x8250 => "RPDO timeout",
        _ => return None,
    })
}

fn emcy_subclass_meaning(high_byte: u16) -> Option<&'static str> {
    Some(match high_byte {
        0x00 => "error reset or no error",
        0x21 => "current, device input side",
        0x22 => "current inside the device",
        0x23 => "current, device output side",
        0x31 => "mains voltage",
        0x32 => "voltage inside the device",
        0x33 => "output voltage",
        0x41 => "ambient temperature",
        0x42 => "device temperature",
        0x61 => "internal software",
        0x62 => "user software",
        0x63 => "data set",
        0x81 => "communication",
        0x82 => "protocol error",
        0xF0 => "additional functions",
        0xFF => "device specific",
        _ => return None,
    })
}

fn emcy_class_meaning(high_nibble: u16) -> &'static str {
    match high_nibble {
        0x1 => "generic error",
        0x2 => "current",
        0x3 => "voltage",
        0x4 => "temperature",
        0x5 => "device hardware",
        0x6 => "device software",
        0x7 => "additional modules",
        0x8 => "monitoring",
        0x9 => "external error",
        _ => "reserved error code",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn emcy_meanings_name_the_specific_code_then_the_class() {
        assert_eq!(
            emcy_code_meaning(0x8130),
            "life guard error or heartbeat error"
        );
        assert_eq!(emcy_code_meaning(0x8100), "communication");
        assert_eq!(emcy_code_meaning(0x4210), "device temperature");
        assert_eq!(emcy_code_meaning(0x5000), "device hardware");
        assert_eq!(emcy_code_meaning(0x0000), "error reset or no error");
        assert_eq!(emcy_code_meaning(0xFF01), "device specific");
        assert_eq!(emcy_code_meaning(0xA000), "reserved error code");
    }
}

//! The text of a fault code, for `Machine.FaultReason` and the events.

// TODO(merge): use lathe_control::fault_code_reason
/// What a supervisor fault code (`lathe_control::Fault::code`) means, in a few words; "no
/// fault" for 0 and "unknown fault code" for codes this build does not know.
pub fn fault_code_reason(code: u32) -> &'static str {
    match code {
        0 => "no fault",
        100 => "radial probe reading is not a finite number",
        101 => "tangential probe reading is not a finite number",
        110 => "radial probe reading out of range (or flagged by the device)",
        111 => "tangential probe reading out of range (or flagged by the device)",
        120 => "radial probe sent no fresh reading",
        121 => "tangential probe sent no fresh reading",
        130 => "radial probe reading stuck",
        131 => "tangential probe reading stuck",
        140 => "probe sensor fault: neither reading is a measurement",
        200 => "radial actuator at its force or stroke limit too long",
        201 => "tangential actuator at its force or stroke limit too long",
        210 => "radial tool vibrates above the supervisor's limit",
        211 => "tangential tool vibrates above the supervisor's limit",
        300 => "missed control deadlines in a row",
        400 => "HAL read failed",
        410 => "HAL write failed",
        _ => "unknown fault code",
    }
}

#[cfg(test)]
mod tests {
    use super::fault_code_reason;

    #[test]
    fn every_supervisor_code_has_its_own_text() {
        let codes = [
            100, 101, 110, 111, 120, 121, 130, 131, 140, 200, 201, 210, 211, 300, 400, 410,
        ];
        for c in codes {
            assert_ne!(fault_code_reason(c), "unknown fault code", "code {c}");
        }
        assert_eq!(fault_code_reason(0), "no fault");
        assert_eq!(fault_code_reason(999), "unknown fault code");
    }
}

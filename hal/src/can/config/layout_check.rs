//! Validation of the PDO layouts: frame length, field widths and bounds, overlaps, and a
//! full scale that covers the required range at the given resolution.

use super::{CanConfig, ConfigError, RpdoLayout, TpdoLayout, push};
use crate::can::{CLASSIC_MAX_LEN_BYTE, FD_VALID_LEN_BYTE, fd_padded_len, is_valid_fd_len};

impl CanConfig {
    pub(super) fn check_layouts(&self, errors: &mut Vec<ConfigError>) {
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

/// The configuration keys of one PDO kind's fields (TPDO: displacements and status; RPDO: forces
/// and control byte).
struct PdoKeys {
    width: &'static str,
    offsets: [&'static str; 2],
    flag_offset: &'static str,
    lsb: &'static str,
    unit: &'static str,
}

const TPDO_KEYS: PdoKeys = PdoKeys {
    width: "displacement_width_byte",
    offsets: ["displacement_offset_byte[0]", "displacement_offset_byte[1]"],
    flag_offset: "status_offset_byte",
    lsb: "displacement_lsb_m",
    unit: "m",
};

const RPDO_KEYS: PdoKeys = PdoKeys {
    width: "force_width_byte",
    offsets: ["force_offset_byte[0]", "force_offset_byte[1]"],
    flag_offset: "control_offset_byte",
    lsb: "force_lsb_n",
    unit: "N",
};

/// What TPDO and RPDO layouts have in common: two scaled integer values (one per axis) and a
/// one-byte flag field in a frame of `len_byte`.
struct PdoShape {
    len_byte: u8,
    value_offset_byte: [u8; 2],
    value_width_byte: u8,
    lsb: f64,
    full_scale: f64,
    flag_offset_byte: u8,
}

fn check_tpdo(
    errors: &mut Vec<ConfigError>,
    table: &str,
    layout: &TpdoLayout,
    fd: bool,
    required_m: f64,
) {
    let shape = PdoShape {
        len_byte: layout.len_byte,
        value_offset_byte: layout.displacement_offset_byte,
        value_width_byte: layout.displacement_width_byte,
        lsb: layout.displacement_lsb_m,
        full_scale: layout.full_scale_m(),
        flag_offset_byte: layout.status_offset_byte,
    };
    check_pdo(errors, table, &shape, &TPDO_KEYS, fd, required_m);
}

fn check_rpdo(
    errors: &mut Vec<ConfigError>,
    table: &str,
    layout: &RpdoLayout,
    fd: bool,
    required_n: f64,
) {
    let shape = PdoShape {
        len_byte: layout.len_byte,
        value_offset_byte: layout.force_offset_byte,
        value_width_byte: layout.force_width_byte,
        lsb: layout.force_lsb_n,
        full_scale: layout.full_scale_n(),
        flag_offset_byte: layout.control_offset_byte,
    };
    check_pdo(errors, table, &shape, &RPDO_KEYS, fd, required_n);
}

/// Width, geometry and scale of one PDO layout; `required` is the range (in `keys.unit`) its
/// full scale must cover.
fn check_pdo(
    errors: &mut Vec<ConfigError>,
    table: &str,
    shape: &PdoShape,
    keys: &PdoKeys,
    fd: bool,
    required: f64,
) {
    let width = shape.value_width_byte;
    check_width(errors, format!("{table}.{}", keys.width), width);
    let value_field = |axis: usize| Field {
        key: keys.offsets[axis],
        offset_byte: shape.value_offset_byte[axis],
        width_byte: width,
    };
    let fields = [
        value_field(0),
        value_field(1),
        Field {
            key: keys.flag_offset,
            offset_byte: shape.flag_offset_byte,
            width_byte: 1,
        },
    ];
    check_pdo_geometry(errors, table, shape.len_byte, fd, &fields);
    check_scale(
        errors,
        table,
        keys.lsb,
        shape.lsb,
        shape.full_scale,
        required,
        keys.unit,
    );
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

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

fn check_positive(errors: &mut Vec<ConfigError>, key: &'static str, value: f64) {
    if !(value.is_finite() && value > 0.0) {
        push(
            errors,
            key,
            format!("{value} must be a finite number above 0"),
        );
    }
}

//! `lathe-avc config-template`: a complete, commented configuration, every key with its unit,
//! default and meaning, as TOML that loads.
//!
//! The documentation is data: [`TABLES`] (one entry per table, in file order) and [`KEYS`] (one
//! entry per key, one file per section: `controller`, `axes`, `daemon`, `can`). The values
//! printed are those of the embedded default (`configs/sim.toml`) and, for tables it leaves out,
//! of the code's defaults ([`lathe_hal::can::CanConfig`]); optional keys that are absent by
//! default are printed commented out, with an example. To add a key to the schema, add one
//! [`KeyDoc`] line to its section's file (and a [`TableDoc`] here for a new table): the tests in
//! `tests/it/config.rs` fail for a serialized key of the schema that has no entry, for an entry
//! that is not in the schema, and for a documented default the code does not have.

use super::load::{ConfigError, EMBEDDED_DEFAULT_NAME, embedded_default};
use std::fmt::Write as _;
use toml::Value;

mod axes;
mod can;
mod controller;
mod daemon;

/// Placeholder in [`KeyDoc::key`] and [`TableDoc::table`] for each axis (`radial`, `tangential`).
pub const AXIS: &str = "<axis>";

/// One table of the configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TableDoc {
    /// Dotted table name (`axes.<axis>.tool`).
    pub table: &'static str,
    /// `[[table]]`: an array of tables (repeatable).
    pub array: bool,
    /// When the table is given, it must list all its keys (their defaults are those of the
    /// whole table when it is absent).
    pub complete: bool,
    /// What it describes.
    pub meaning: &'static str,
}

/// One key of the configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct KeyDoc {
    /// Dotted key (`axes.<axis>.tool.mass_kg`); its table is everything before the last dot.
    pub key: &'static str,
    /// Unit (`Hz`, `N/m`, `-` for none, `text`, `bool`, `COB-ID` ...).
    pub unit: &'static str,
    /// [`REQUIRED`], [`NONE`] (optional, absent by default) or the default as a TOML literal.
    pub default: &'static str,
    /// For a key absent by default: a value to show, commented out.
    pub example: Option<&'static str>,
    /// What it means, with its range.
    pub meaning: &'static str,
}

/// [`KeyDoc::default`] of a key that must be given.
pub const REQUIRED: &str = "required";
/// [`KeyDoc::default`] of an optional key that is absent by default.
pub const NONE: &str = "none";

const fn table(table: &'static str, meaning: &'static str) -> TableDoc {
    TableDoc {
        table,
        array: false,
        complete: false,
        meaning,
    }
}

const fn key(
    key: &'static str,
    unit: &'static str,
    default: &'static str,
    meaning: &'static str,
) -> KeyDoc {
    KeyDoc {
        key,
        unit,
        default,
        example: None,
        meaning,
    }
}

const fn absent(
    key: &'static str,
    unit: &'static str,
    example: &'static str,
    meaning: &'static str,
) -> KeyDoc {
    KeyDoc {
        key,
        unit,
        default: NONE,
        example: Some(example),
        meaning,
    }
}

/// Every table, in the order of the template.
pub const TABLES: &[TableDoc] = &[
    table(
        "controller",
        "loop rate, augmentation and disturbance model of both axes",
    ),
    table(
        "cutting",
        "the operation being run (paper sections 3 and 5)",
    ),
    table(
        "microhardness",
        "population statistics of the workpiece's microhardness (section 2)",
    ),
    table(
        "axes.<axis>",
        "one axis of the active tool holder: radial (x, depth of cut) or tangential (y)",
    ),
    table("axes.<axis>.tool", "the tool-actuator assembly, eq. 25"),
    table(
        "axes.<axis>.actuator",
        "the magnetostrictive actuator's limits",
    ),
    table(
        "axes.<axis>.force_model",
        "the linearized dynamic cutting-force model, eqs. 23/28: X[k+1] = A X + B x, f = output_scale (C X + D x), x the tool displacement about the operating point (m), f the dynamic cutting force (N); or give force_model_file instead",
    ),
    table("axes.<axis>.probe", "the displacement probe on the tool"),
    table(
        "axes.<axis>.lqg",
        "LQG weights and the noise the Kalman filter assumes: J = sum(q_x x^2 + q_v v^2 + q_f f_c^2 + r u^2)",
    ),
    table(
        "axes.<axis>.disturbance_model",
        "optional: the controller's model of the forces it cannot measure (resonators, hardness, bias), which the Kalman filter estimates and the regulator cancels; never the truth's machine_mode tables; disturbance-fit fills it from a passive record",
    ),
    TableDoc {
        table: "axes.<axis>.disturbance_model.resonator",
        array: true,
        complete: true,
        meaning: "repeatable (at most 6): a narrow-band force, white noise through s'' + 2 zeta w s' + w^2 s = w^2 e",
    },
    TableDoc {
        table: "axes.<axis>.disturbance_model.probe_resonator",
        array: true,
        complete: true,
        meaning: "repeatable (at most 2): a band of the probe signal the filter treats as noise, not as the tool's motion (the tool's own modes beyond the model: a roll-off against spillover), white noise through s'' + 2 zeta w s' + w^2 s = w^2 e added to the reading",
    },
    TableDoc {
        table: "axes.<axis>.machine_mode",
        array: true,
        complete: true,
        meaning: "truth plant only, repeatable (default none): a machine-structure mode transmitting a narrow-band base force (figure 8)",
    },
    TableDoc {
        table: "axes.<axis>.spindle_order",
        array: true,
        complete: true,
        meaning: "truth plant only, repeatable (default none): a base force periodic with the spindle, force_N (rpm / cutting.spindle_speed_rpm)^speed_exponent sin(2 pi order rpm/60 t + phase), the phase random from the seed (imbalance at order 1, a gear mesh at its tooth count; a fractional order is a bearing's ball pass, not a harmonic); none with the spindle stopped",
    },
    TableDoc {
        table: "axes.<axis>.tool_mode",
        array: true,
        complete: true,
        meaning: "truth plant, design screen and `lobes --truth` only, repeatable (at most 2, default none): a structural mode of the tool beyond the actuator, a mass on a spring of the chain holder -> shank -> insert, the last carrying the cutting edge",
    },
    table(
        "sim",
        "the truth plant of `simulate` and of the sim backend",
    ),
    table("hal", "the hardware backend the daemon drives"),
    table("realtime", "real-time scheduling of the control thread"),
    table(
        "supervisor",
        "safety supervisor thresholds, in control cycles",
    ),
    table(
        "chatter",
        "the online chatter detector's thresholds (guide: docs/src/monitoring.md, \"Chatter detection\")",
    ),
    table("telemetry", "live telemetry over iceoryx2 shared memory"),
    table(
        "gateway",
        "the OPC UA gateway (`lathe-avc gateway`, a separate process): endpoint, PKI, users, state",
    ),
    table(
        "can",
        "the CAN bus of the socketcan backend (the guide's CAN chapter, docs/src/can.md); absent: these defaults",
    ),
    TableDoc {
        table: "can.tpdo_classic",
        array: false,
        complete: true,
        meaning: "the probe's TPDO on a classic bus (fd = false): a given table must list all its keys",
    },
    TableDoc {
        table: "can.tpdo_fd",
        array: false,
        complete: true,
        meaning: "the probe's TPDO on a CAN FD bus (fd = true): a given table must list all its keys",
    },
    TableDoc {
        table: "can.rpdo_classic",
        array: false,
        complete: true,
        meaning: "the amplifier's RPDO on a classic bus: a given table must list all its keys",
    },
    TableDoc {
        table: "can.rpdo_fd",
        array: false,
        complete: true,
        meaning: "the amplifier's RPDO on a CAN FD bus: a given table must list all its keys",
    },
];

/// Every key, grouped by table in the order of [`TABLES`]: the sections' lists, in file order.
pub const KEYS: &[KeyDoc] = &ALL_KEYS;

const ALL_KEYS: [KeyDoc;
    controller::KEYS.len() + axes::KEYS.len() + daemon::KEYS.len() + can::KEYS.len()] =
    concat([controller::KEYS, axes::KEYS, daemon::KEYS, can::KEYS]);

/// The sections' keys as one array (`N` their total).
const fn concat<const N: usize>(sections: [&[KeyDoc]; 4]) -> [KeyDoc; N] {
    let mut out = [key("", "", "", ""); N];
    let mut n = 0;
    let mut s = 0;
    while s < sections.len() {
        let mut i = 0;
        while i < sections[s].len() {
            out[n] = sections[s][i];
            n += 1;
            i += 1;
        }
        s += 1;
    }
    assert!(n == N, "the sections' keys fill KEYS exactly");
    out
}

/// The axes, in file order.
pub const AXIS_NAMES: [&str; 2] = ["radial", "tangential"];

/// The values the template prints: the embedded default's, with the `[can]` table of the
/// code's defaults added, as a TOML tree.
pub fn default_values() -> Result<toml::Table, ConfigError> {
    let loaded = embedded_default()?;
    let serialize_error = |what: &str, e: toml::ser::Error| ConfigError {
        source_name: EMBEDDED_DEFAULT_NAME.to_string(),
        problems: vec![super::Problem {
            key: what.to_string(),
            location: None,
            message: format!("does not serialize: {e}"),
        }],
    };
    let mut values = toml::Table::try_from(&loaded.config).map_err(|e| serialize_error("", e))?;
    let can =
        toml::Table::try_from(loaded.config.can_config()).map_err(|e| serialize_error("can", e))?;
    values.insert("can".into(), Value::Table(can));
    Ok(values)
}

/// The template text.
pub fn template() -> Result<String, ConfigError> {
    let values = default_values()?;
    let mut out = String::new();
    out.push_str(HEADER);
    // Top-level keys (before any table header, where TOML puts them).
    for k in KEYS.iter().filter(|k| table_of(k.key).is_empty()) {
        let _ = writeln!(out);
        write_key(&mut out, k, values.get(k.key), true, false);
    }
    let mut i = 0;
    while i < TABLES.len() {
        if !TABLES[i].table.contains(AXIS) {
            write_table(&mut out, &TABLES[i], TABLES[i].table, true, &values);
            i += 1;
            continue;
        }
        // The run of per-axis tables, written axis by axis.
        let run: Vec<&TableDoc> = TABLES[i..]
            .iter()
            .take_while(|t| t.table.contains(AXIS))
            .collect();
        for (n, axis) in AXIS_NAMES.iter().enumerate() {
            let _ = write!(
                out,
                "\n# {:-<94}",
                format!("------------------ {axis} axis ")
            );
            let _ = writeln!(out);
            for t in &run {
                write_table(&mut out, t, &t.table.replace(AXIS, axis), n == 0, &values);
            }
        }
        i += run.len();
    }
    Ok(out)
}

const HEADER: &str = "\
# lathe-avc configuration template (`lathe-avc config-template`): every key, with its unit,
# default and meaning. The values are those of the embedded default, configs/sim.toml (the
# simulated lathe, physically scaled), and of the code's defaults for [can]; the file loads as
# it is. Keys marked `required` must be given; the others may be left out and take their
# default. Commented-out keys are absent by default. Units are in the key names (_hz, _m, _N,
# _kg ...); unknown keys are refused. The guide's configuration reference (docs/src/configuration.md) has the details.
";

fn write_table(out: &mut String, t: &TableDoc, name: &str, first: bool, values: &toml::Table) {
    let keys: Vec<&KeyDoc> = KEYS.iter().filter(|k| table_of(k.key) == t.table).collect();
    let value = lookup(values, name);
    let _ = writeln!(out);
    if first || !t.table.contains(AXIS) {
        wrap_comment(out, &format!("[{}]: {}", t.table, t.meaning));
    }
    if t.array {
        let elements: Vec<&toml::Table> = match value {
            Some(Value::Array(a)) => a.iter().filter_map(Value::as_table).collect(),
            _ => Vec::new(),
        };
        if elements.is_empty() {
            let _ = writeln!(out, "# [[{name}]]");
            for k in &keys {
                write_key(out, k, None, true, true);
            }
        }
        for (i, element) in elements.iter().enumerate() {
            if i > 0 {
                let _ = writeln!(out);
            }
            let _ = writeln!(out, "[[{name}]]");
            for k in &keys {
                let v = element.get(leaf_of(k.key));
                write_key(out, k, v, first && i == 0, false);
            }
        }
        return;
    }
    let _ = writeln!(out, "[{name}]");
    let table = value.and_then(Value::as_table);
    for k in &keys {
        let v = table.and_then(|t| t.get(leaf_of(k.key)));
        write_key(out, k, v, first, false);
    }
}

/// One key: its documentation (when `documented`) and `key = value`, commented out when the
/// key has no value here (or `commented`).
fn write_key(
    out: &mut String,
    k: &KeyDoc,
    value: Option<&Value>,
    documented: bool,
    commented: bool,
) {
    if documented {
        let default = match k.default {
            REQUIRED => "required".to_string(),
            NONE => "none".to_string(),
            d => format!("default {d}"),
        };
        wrap_comment(out, &format!("{} [{}; {default}]", k.meaning, k.unit));
    }
    let leaf = leaf_of(k.key);
    match (value, k.example) {
        (Some(v), _) if !commented => {
            let _ = writeln!(out, "{leaf} = {}", format_value(v, k.unit));
        }
        (Some(v), _) => {
            let _ = writeln!(out, "# {leaf} = {}", format_value(v, k.unit));
        }
        (None, Some(example)) => {
            let _ = writeln!(out, "# {leaf} = {example}");
        }
        (None, None) => {
            let _ = writeln!(out, "# {leaf} = {}", k.default);
        }
    }
}

/// `# text`, wrapped at 96 columns.
fn wrap_comment(out: &mut String, text: &str) {
    let mut line = String::from("#");
    for word in text.split_whitespace() {
        if line.len() + 1 + word.len() > 96 && line.len() > 1 {
            let _ = writeln!(out, "{line}");
            line = String::from("#  ");
        }
        line.push(' ');
        line.push_str(word);
    }
    let _ = writeln!(out, "{line}");
}

/// The table part of a dotted key.
pub fn table_of(key: &str) -> &str {
    key.rsplit_once('.').map_or("", |(t, _)| t)
}

/// The last part of a dotted key.
pub fn leaf_of(key: &str) -> &str {
    key.rsplit_once('.').map_or(key, |(_, k)| k)
}

fn lookup<'a>(values: &'a toml::Table, dotted: &str) -> Option<&'a Value> {
    let mut parts = dotted.split('.');
    let mut v = values.get(parts.next()?)?;
    for p in parts {
        v = v.as_table()?.get(p)?;
    }
    Some(v)
}

/// A value as TOML text: COB-IDs and node ids in hexadecimal, floats in a form that reads back
/// as the same number (exponent for very small and large ones), matrices on one line.
pub fn format_value(v: &Value, unit: &str) -> String {
    match v {
        Value::Integer(i) if unit == "COB-ID" || unit == "node id" => format!("{i:#05x}"),
        Value::Integer(i) => i.to_string(),
        Value::Float(x) => format_float(*x),
        Value::Array(items) => {
            let parts: Vec<String> = items.iter().map(|i| format_value(i, unit)).collect();
            format!("[{}]", parts.join(", "))
        }
        other => other.to_string(),
    }
}

fn format_float(x: f64) -> String {
    let a = x.abs();
    if x == 0.0 {
        "0.0".into()
    } else if x.fract() == 0.0 && a < 1e6 {
        format!("{x:.1}")
    } else if !(1e-3..1e6).contains(&a) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_read_back_as_the_same_number() {
        for x in [
            0.0, 1.0, 14.6e6, 5e-8, 1e12, 0.05, 1.145, -0.4435, 1e-9, 2e-3, 365.0,
        ] {
            let text = format!("x = {}", format_float(x));
            let t: toml::Table = toml::from_str(&text).unwrap_or_else(|e| panic!("{text}: {e}"));
            assert_eq!(t["x"].as_float(), Some(x), "{text}");
        }
        assert_eq!(format_value(&Value::Integer(0x80), "COB-ID"), "0x080");
    }

    #[test]
    fn every_key_belongs_to_a_documented_table() {
        for k in KEYS.iter().filter(|k| !table_of(k.key).is_empty()) {
            assert!(
                TABLES.iter().any(|t| t.table == table_of(k.key)),
                "{} has no table entry",
                k.key
            );
        }
    }
}

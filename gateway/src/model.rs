//! The information model: one `Machine` object under Objects in namespace
//! [`MACHINE_NAMESPACE_URI`], string node ids `Machine.<path>` (README, "Shop-floor
//! integration", has the table).

use crate::feed::{Figure, Quality, Snapshot};
use crate::{AxisMargins, MachineIdentity, Recommendation};
use opcua::server::address_space::{
    AccessLevel, AddressSpace, EventNotifier, MethodBuilder, ObjectBuilder, VariableBuilder,
};
use opcua::types::{
    Argument, DataTypeId, DataValue, DateTime, EUInformation, ExtensionObject, LocalizedText,
    NodeId, ObjectId, ObjectTypeId, QualifiedName, StatusCode, UAString, VariableTypeId, Variant,
};

/// The namespace of the machine's nodes.
pub const MACHINE_NAMESPACE_URI: &str = "urn:lathe-avc:machine";
/// Period of the value updates, s (10 Hz: the 10 kHz stream is never pushed to clients).
pub const UPDATE_PERIOD_S: f64 = 0.1;

/// An engineering unit: UNECE common code, symbol, description.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Unit(&'static str, &'static str, &'static str);

pub(crate) const METRE: Unit = Unit("MTR", "m", "metre");
pub(crate) const NEWTON: Unit = Unit("NEW", "N", "newton");
pub(crate) const PERCENT: Unit = Unit("P1", "%", "percent");
pub(crate) const HERTZ: Unit = Unit("HTZ", "Hz", "hertz");
pub(crate) const SECOND: Unit = Unit("SEC", "s", "second");
pub(crate) const MICROSECOND: Unit = Unit("4H", "us", "microsecond");
pub(crate) const DECIBEL: Unit = Unit("2N", "dB", "decibel");
pub(crate) const DEGREE: Unit = Unit("DD", "deg", "degree (unit of angle)");
pub(crate) const ONE: Unit = Unit("C62", "1", "one (a ratio)");
pub(crate) const REV_PER_MINUTE: Unit = Unit("RPM", "r/min", "revolutions per minute");
pub(crate) const MILLIMETRE: Unit = Unit("MMT", "mm", "millimetre");

/// OPC UA's UnitId of a UNECE common code: its characters packed as bytes (Part 8, 5.6.3).
pub(crate) fn unit_id(code: &str) -> i32 {
    code.bytes().fold(0i32, |acc, b| (acc << 8) | i32::from(b))
}

fn eu_information(u: Unit) -> EUInformation {
    EUInformation {
        namespace_uri: UAString::from("http://www.opcfoundation.org/UA/units/un/cefact"),
        unit_id: unit_id(u.0),
        display_name: LocalizedText::new("en", u.1),
        description: LocalizedText::new("en", u.2),
    }
}

/// The node id of `Machine.<path>` (or `Machine` itself for an empty path).
pub(crate) fn node(ns: u16, path: &str) -> NodeId {
    if path.is_empty() {
        NodeId::new(ns, "Machine")
    } else {
        NodeId::new(ns, format!("Machine.{path}"))
    }
}

/// The axes' object names, indexed like the telemetry's axes.
pub(crate) const AXIS_OBJECTS: [&str; 2] = ["Radial", "Tangential"];

/// The per-axis analog values: browse name and unit.
pub(crate) const AXIS_VALUES: [(&str, Unit); 6] = [
    ("DisplacementRms1s", METRE),
    ("DisplacementRms10s", METRE),
    ("VibrationReduction", PERCENT),
    ("ControlForceRms", NEWTON),
    ("ControlForcePeak", NEWTON),
    ("SaturatedFraction", PERCENT),
];

/// The per-axis chatter detector's analog values (under `<axis>.Chatter`, beside `Detected`).
pub(crate) const CHATTER_VALUES: [(&str, Unit); 2] = [("Frequency", HERTZ), ("Severity", ONE)];

/// The methods of the Machine object: name and input arguments (name, description).
pub(crate) const METHODS: [(&str, &[(&str, &str)]); 3] = [
    ("ResetFault", &[]),
    ("RequestStop", &[]),
    (
        "SetSpindleSpeed",
        &[(
            "rpm",
            "the spindle speed the daemon is told, rev/min (finite, >= 0)",
        )],
    ),
];

/// A browse name in the machine's namespace (clients browse `<ns>:Name`).
fn qn(id: &NodeId, name: &str) -> QualifiedName {
    QualifiedName::new(id.namespace, name)
}

fn object(space: &mut AddressSpace, parent: &NodeId, name: &str) -> NodeId {
    let id = &child(parent, name);
    ObjectBuilder::new(id, qn(id, name), name)
        .component_of(parent.clone())
        .has_type_definition(ObjectTypeId::BaseObjectType)
        .insert(space);
    id.clone()
}

/// The node id of `name` under `parent`: `<parent's id>.<name>`.
fn child(parent: &NodeId, name: &str) -> NodeId {
    NodeId::new(
        parent.namespace,
        format!("{}.{name}", parent.identifier_text()),
    )
}

fn variable(
    space: &mut AddressSpace,
    parent: &NodeId,
    name: &str,
    data_type: DataTypeId,
    value: impl Into<Variant>,
) {
    let id = &child(parent, name);
    VariableBuilder::new(id, qn(id, name), name)
        .component_of(parent.clone())
        .has_type_definition(VariableTypeId::BaseDataVariableType)
        .data_type(data_type)
        .value(value)
        .access_level(AccessLevel::CURRENT_READ)
        .user_access_level(AccessLevel::CURRENT_READ)
        .insert(space);
}

fn analog(space: &mut AddressSpace, parent: &NodeId, name: &str, unit: Unit, value: f64) {
    let id = &child(parent, name);
    VariableBuilder::new(id, qn(id, name), name)
        .component_of(parent.clone())
        .has_type_definition(VariableTypeId::BaseAnalogType)
        .data_type(DataTypeId::Double)
        .value(value)
        .access_level(AccessLevel::CURRENT_READ)
        .user_access_level(AccessLevel::CURRENT_READ)
        .insert(space);
    let eu_id = child(id, "EngineeringUnits");
    VariableBuilder::new(&eu_id, "EngineeringUnits", "EngineeringUnits")
        .property_of(id.clone())
        .has_type_definition(VariableTypeId::PropertyType)
        .data_type(DataTypeId::EUInformation)
        .value(ExtensionObject::from_message(eu_information(unit)))
        .access_level(AccessLevel::CURRENT_READ)
        .user_access_level(AccessLevel::CURRENT_READ)
        .insert(space);
}

/// A string node id's text.
trait IdentifierText {
    fn identifier_text(&self) -> String;
}

impl IdentifierText for NodeId {
    fn identifier_text(&self) -> String {
        match &self.identifier {
            opcua::types::Identifier::String(s) => s.as_ref().to_string(),
            other => other.to_string(),
        }
    }
}

/// Builds the model into `space`.
pub(crate) fn build(space: &mut AddressSpace, ns: u16, identity: &MachineIdentity) {
    use DataTypeId::{Boolean, String as Text, UInt32, UInt64};
    let machine = node(ns, "");
    ObjectBuilder::new(&machine, qn(&machine, "Machine"), "Machine")
        .organized_by(ObjectId::ObjectsFolder)
        .has_type_definition(ObjectTypeId::BaseObjectType)
        .event_notifier(EventNotifier::SUBSCRIBE_TO_EVENTS)
        .insert(space);
    variable(space, &machine, "Online", Boolean, false);
    variable(space, &machine, "State", Text, "offline");
    variable(space, &machine, "StateCode", UInt32, 0u32);
    variable(space, &machine, "FaultCode", UInt32, 0u32);
    variable(space, &machine, "FaultReason", Text, "");
    for axis in AXIS_OBJECTS {
        let id = object(space, &machine, axis);
        for (name, unit) in AXIS_VALUES {
            analog(space, &id, name, unit, f64::NAN);
        }
        let chatter = object(space, &id, "Chatter");
        variable(space, &chatter, "Detected", Boolean, false);
        for (name, unit) in CHATTER_VALUES {
            analog(space, &chatter, name, unit, f64::NAN);
        }
    }
    analog(space, &machine, "SpindleSpeed", REV_PER_MINUTE, f64::NAN);
    analog(
        space,
        &machine,
        "RecommendedSpindleSpeed",
        REV_PER_MINUTE,
        f64::NAN,
    );
    analog(
        space,
        &machine,
        "RecommendedSpindleSpeedDepthLimit",
        MILLIMETRE,
        f64::NAN,
    );
    let health = object(space, &machine, "LoopHealth");
    variable(space, &health, "Cycles", UInt64, 0u64);
    variable(space, &health, "MissedDeadlines", UInt64, 0u64);
    analog(space, &health, "WakeLatencyP99", MICROSECOND, f64::NAN);
    configuration(space, &machine, identity);
    methods(space, ns, &machine);
}

/// `Machine.Configuration`: the configuration's identity and the design's margins.
fn configuration(space: &mut AddressSpace, machine: &NodeId, identity: &MachineIdentity) {
    use DataTypeId::String as Text;
    let cfg = object(space, machine, "Configuration");
    variable(space, &cfg, "File", Text, identity.config_file.as_str());
    variable(space, &cfg, "Hash", Text, identity.config_sha256.as_str());
    analog(space, &cfg, "LoopRate", HERTZ, identity.loop_rate_hz);
    analog(
        space,
        &cfg,
        "ActuationDelay",
        SECOND,
        identity.actuation_delay_s,
    );
    for (axis, m) in AXIS_OBJECTS.iter().zip(identity.margins) {
        let id = object(space, &cfg, axis);
        let AxisMargins {
            gain_margin_db,
            phase_margin_deg,
            delay_margin_s,
        } = m;
        analog(space, &id, "GainMargin", DECIBEL, gain_margin_db);
        analog(space, &id, "PhaseMargin", DEGREE, phase_margin_deg);
        analog(space, &id, "DelayMargin", SECOND, delay_margin_s);
    }
}

/// The operator methods on `Machine`, with their input arguments.
fn methods(space: &mut AddressSpace, ns: u16, machine: &NodeId) {
    for (name, inputs) in METHODS {
        let id = node(ns, name);
        let mut method = MethodBuilder::new(&id, qn(&id, name), name)
            .component_of(machine.clone())
            .executable(true)
            .user_executable(true);
        if !inputs.is_empty() {
            let arguments: Vec<Argument> = inputs
                .iter()
                .map(|(arg, description)| Argument {
                    name: UAString::from(*arg),
                    data_type: DataTypeId::Double.into(),
                    value_rank: -1,
                    array_dimensions: None,
                    description: LocalizedText::new("en", description),
                })
                .collect();
            method = method.input_args(space, &child(&id, "InputArguments"), &arguments);
        }
        method.insert(space);
    }
}

/// UTC OPC UA time of a CLOCK_MONOTONIC instant, with the gateway's realtime-minus-monotonic
/// offset (same host as the daemon).
pub(crate) fn utc_of_monotonic(monotonic_ns: u64, utc_offset_ns: i128) -> DateTime {
    /// 100 ns ticks from 1601-01-01 to 1970-01-01.
    const UNIX_EPOCH_TICKS: i128 = 116_444_736_000_000_000;
    let unix_ns = i128::from(monotonic_ns) + utc_offset_ns;
    DateTime::from((unix_ns / 100 + UNIX_EPOCH_TICKS).clamp(0, i128::from(i64::MAX - 1)) as i64)
}

fn status(q: Quality) -> StatusCode {
    match q {
        Quality::Good => StatusCode::Good,
        Quality::Uncertain => StatusCode::Uncertain,
        Quality::NoData => StatusCode::BadNoData,
        Quality::NoCommunication => StatusCode::BadNoCommunication,
    }
}

/// The values of a snapshot, as (node, data value) pairs; `recommendation` is that of the
/// snapshot's spindle speed.
pub(crate) fn values(
    ns: u16,
    s: &Snapshot,
    utc_offset_ns: i128,
    recommendation: Option<Recommendation>,
) -> Vec<(NodeId, DataValue)> {
    let now = DateTime::now();
    let source = if s.source_monotonic_ns == 0 {
        now
    } else {
        utc_of_monotonic(s.source_monotonic_ns, utc_offset_ns)
    };
    let comm = if s.online {
        StatusCode::Good
    } else {
        StatusCode::BadNoCommunication
    };
    let dv = |v: Variant, status: StatusCode, source: DateTime| DataValue {
        value: Some(v),
        status: Some(status),
        source_timestamp: Some(source),
        source_picoseconds: None,
        server_timestamp: Some(now),
        server_picoseconds: None,
    };
    let fig = |f: Figure| dv(Variant::from(f.value), status(f.quality), source);
    let mut out = vec![
        (
            node(ns, "Online"),
            dv(s.online.into(), StatusCode::Good, now),
        ),
        (
            node(ns, "State"),
            dv(s.state.as_str().into(), StatusCode::Good, source),
        ),
        (node(ns, "StateCode"), dv(s.state_code.into(), comm, source)),
        (node(ns, "FaultCode"), dv(s.fault_code.into(), comm, source)),
        (
            node(ns, "FaultReason"),
            dv(s.fault_reason.into(), comm, source),
        ),
        (
            node(ns, "LoopHealth.Cycles"),
            dv(s.cycles.into(), comm, source),
        ),
        (
            node(ns, "LoopHealth.MissedDeadlines"),
            dv(s.missed_deadlines.into(), comm, source),
        ),
        (
            node(ns, "LoopHealth.WakeLatencyP99"),
            fig(s.wake_latency_p99_us),
        ),
    ];
    out.extend(operator_values(
        ns,
        s,
        recommendation,
        comm,
        &|v, status| dv(v, status, source),
    ));
    for (axis, a) in AXIS_OBJECTS.iter().zip(&s.axes) {
        let figures = [
            a.displacement_rms_1s_m,
            a.displacement_rms_10s_m,
            a.vibration_reduction_percent,
            a.control_force_rms_n,
            a.control_force_peak_n,
            a.saturated_percent,
        ];
        for ((name, _), f) in AXIS_VALUES.iter().zip(figures) {
            out.push((node(ns, &format!("{axis}.{name}")), fig(f)));
        }
    }
    out
}

/// The chatter detector's, the spindle speed's and the recommendation's values of a snapshot,
/// `dv` making a value of the snapshot's update (its SourceTimestamp) with a status; `comm` the
/// status of what the newest sample carries.
fn operator_values(
    ns: u16,
    s: &Snapshot,
    recommendation: Option<Recommendation>,
    comm: StatusCode,
    dv: &dyn Fn(Variant, StatusCode) -> DataValue,
) -> Vec<(NodeId, DataValue)> {
    let speed_status = if !s.online {
        StatusCode::BadNoCommunication
    } else if recommendation.is_none() {
        StatusCode::BadNoData
    } else {
        StatusCode::Good
    };
    let recommended = |f: fn(&Recommendation) -> f64| {
        dv(
            recommendation.as_ref().map_or(f64::NAN, f).into(),
            speed_status,
        )
    };
    let mut out = vec![
        (
            node(ns, "SpindleSpeed"),
            dv(s.spindle_speed_rpm.into(), comm),
        ),
        (
            node(ns, "RecommendedSpindleSpeed"),
            recommended(|r| r.spindle_speed_rpm),
        ),
        (
            node(ns, "RecommendedSpindleSpeedDepthLimit"),
            recommended(|r| r.depth_limit_mm),
        ),
    ];
    for (axis, c) in AXIS_OBJECTS.iter().zip(&s.chatter) {
        out.extend([
            (
                node(ns, &format!("{axis}.Chatter.Detected")),
                dv(c.detected.into(), comm),
            ),
            (
                node(ns, &format!("{axis}.Chatter.Frequency")),
                dv(c.frequency_hz.into(), comm),
            ),
            (
                node(ns, &format!("{axis}.Chatter.Severity")),
                dv(c.severity.into(), comm),
            ),
        ]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unece_codes_pack_as_opc_ua_unit_ids() {
        // Part 8's example: "MTR" (metre) is 5067858.
        assert_eq!(unit_id("MTR"), 5_067_858);
        assert_eq!(unit_id("4H"), (0x34 << 8) | 0x48);
    }

    #[test]
    fn monotonic_times_map_to_utc() {
        // 2026-01-01T00:00:00Z is 1767225600 s after the Unix epoch.
        let t = utc_of_monotonic(5_000_000_000, 1_767_225_600_000_000_000 - 5_000_000_000);
        assert_eq!(t.as_chrono().timestamp(), 1_767_225_600);
    }
}

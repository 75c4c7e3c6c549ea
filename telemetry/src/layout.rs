//! The memory layout of [`TelemetrySample`], for subscribers in other languages.
//!
//! Every field's offset (`core::mem::offset_of!`), size and Rust type, the structures' sizes and
//! alignments, and the iceoryx2 type name. `examples/subscribers/python/check_layout.py`
//! compares a ctypes mirror against it (the app's `tests/subscribers.rs` runs both);
//! `cargo run -p lathe-telemetry --example sample_layout` prints it as JSON.
//!
//! `AxisTelemetry::flags` bits (the `FLAG_*` constants of `sample.rs`): 0 measurement used,
//! 1 force saturated, 2 stroke limited, 3 probe fault, 4 passive (the daemon runs `run
//! --passive`), 5 chatter (the daemon's detector declares chatter on the axis). The other bits
//! are zero. Version 2 added bit 5, the `chatter_*` fields at the end of `AxisTelemetry` and
//! `spindle_speed_rpm` before `axes`.

use super::sample::{
    AxisTelemetry, TELEMETRY_SAMPLE_VERSION, TELEMETRY_TYPE_NAME, TelemetrySample,
};
use serde::Serialize;

/// One field of a `repr(C)` structure.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct FieldLayout {
    /// Field name, as in the Rust source.
    pub name: &'static str,
    /// Offset from the start of the structure, bytes.
    pub offset: usize,
    /// Size, bytes.
    pub size: usize,
    /// Rust type, without module paths (`u64`, `[f64; 12]`, `[AxisTelemetry; 2]`).
    pub rust_type: String,
}

/// A `repr(C)` structure: size, alignment and fields in declaration order.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct StructLayout {
    /// Type name in Rust.
    pub name: &'static str,
    /// `size_of`, bytes.
    pub size: usize,
    /// `align_of`, bytes.
    pub alignment: usize,
    /// The fields, in declaration order.
    pub fields: Vec<FieldLayout>,
}

/// The sample's layout as a whole.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct SampleLayout {
    /// [`TELEMETRY_SAMPLE_VERSION`].
    pub version: u32,
    /// The iceoryx2 type name of the payload ([`TELEMETRY_TYPE_NAME`], the `type_name`
    /// attribute of [`TelemetrySample`]).
    pub iceoryx2_type_name: &'static str,
    /// [`TelemetrySample`].
    pub sample: StructLayout,
    /// [`AxisTelemetry`] (the element of `TelemetrySample::axes`).
    pub axis: StructLayout,
}

/// A Rust type name without its module paths: `[lathe_telemetry::sample::AxisTelemetry; 2]`
/// becomes `[AxisTelemetry; 2]`.
fn short_type_name<F>() -> String {
    let full = core::any::type_name::<F>();
    let mut out = String::with_capacity(full.len());
    let mut word = String::new();
    for c in full.chars() {
        if c.is_alphanumeric() || c == '_' || c == ':' {
            word.push(c);
        } else {
            out.push_str(word.rsplit("::").next().unwrap_or(&word));
            word.clear();
            out.push(c);
        }
    }
    out.push_str(word.rsplit("::").next().unwrap_or(&word));
    out
}

/// The size and type of a field, from a projection (no instance needed).
fn field_of<S, F>(_project: fn(&S) -> &F) -> (usize, String) {
    (core::mem::size_of::<F>(), short_type_name::<F>())
}

macro_rules! fields {
    ($ty:ident: $($field:ident),+ $(,)?) => {
        vec![$({
            let (size, rust_type) = field_of::<$ty, _>(|s| &s.$field);
            FieldLayout {
                name: stringify!($field),
                offset: core::mem::offset_of!($ty, $field),
                size,
                rust_type,
            }
        }),+]
    };
}

/// The layout of [`TelemetrySample`] and [`AxisTelemetry`] as compiled.
pub fn sample_layout() -> SampleLayout {
    SampleLayout {
        version: TELEMETRY_SAMPLE_VERSION,
        iceoryx2_type_name: TELEMETRY_TYPE_NAME,
        sample: StructLayout {
            name: "TelemetrySample",
            size: core::mem::size_of::<TelemetrySample>(),
            alignment: core::mem::align_of::<TelemetrySample>(),
            fields: fields!(TelemetrySample: sequence, cycle, timestamp_ns, publish_timestamp_ns,
                run_id, state, fault_code, dropped_samples, missed_deadlines, wake_latency_ns,
                compute_ns, loop_rate_hz, version, decimation, spindle_speed_rpm, axes),
        },
        axis: StructLayout {
            name: "AxisTelemetry",
            size: core::mem::size_of::<AxisTelemetry>(),
            alignment: core::mem::align_of::<AxisTelemetry>(),
            fields: fields!(AxisTelemetry: measured_m, states, n_states, flags, force_lqg_n,
                force_p_n, force_applied_n, force_limit_n, estimated_cutting_force_n,
                estimated_disturbance_n, chatter_frequency_hz, chatter_severity, chatter_since_ns),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The listed fields tile each structure exactly: in order, no padding, nothing left out (a
    /// field added to the structure but not to the list leaves a hole or a tail).
    #[test]
    fn the_fields_tile_each_structure_without_padding() {
        let layout = sample_layout();
        for s in [&layout.sample, &layout.axis] {
            let mut end = 0;
            for f in &s.fields {
                assert_eq!(
                    f.offset, end,
                    "{}.{} after a hole or out of order",
                    s.name, f.name
                );
                end = f.offset + f.size;
            }
            assert_eq!(end, s.size, "{}: fields end at {end} of {}", s.name, s.size);
        }
        assert_eq!(layout.sample.size, 464);
        assert_eq!(layout.sample.alignment, 8);
        assert_eq!(layout.axis.size, 184);
    }

    #[test]
    fn type_names_lose_their_module_paths() {
        let layout = sample_layout();
        let ty = |s: &StructLayout, n: &str| {
            s.fields
                .iter()
                .find(|f| f.name == n)
                .map(|f| f.rust_type.clone())
        };
        assert_eq!(ty(&layout.sample, "sequence").as_deref(), Some("u64"));
        assert_eq!(
            ty(&layout.sample, "axes").as_deref(),
            Some("[AxisTelemetry; 2]")
        );
        assert_eq!(ty(&layout.axis, "states").as_deref(), Some("[f64; 12]"));
        assert_eq!(ty(&layout.axis, "flags").as_deref(), Some("u32"));
    }

    /// The constant is the name iceoryx2 registers for the payload.
    #[test]
    fn the_type_name_constant_is_the_iceoryx2_type_name() {
        use iceoryx2::prelude::ZeroCopySend;
        // SAFETY: type_name only returns the attribute's string.
        let name = unsafe { <TelemetrySample as ZeroCopySend>::type_name() };
        assert_eq!(name, TELEMETRY_TYPE_NAME);
    }
}

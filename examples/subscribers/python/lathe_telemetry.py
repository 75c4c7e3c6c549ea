"""The lathe-avc telemetry sample as a ctypes structure.

Mirrors `lathe_telemetry::TelemetrySample` (telemetry/src/sample.rs), layout version 2, field
for field: `#[repr(C)]` there, ctypes' native C layout here, so offsets, sizes and the alignment
agree. `check_layout.py` compares this structure with the layout the Rust side prints
(`tests/subscribers.rs` runs both); change the two together, and bump the version and the type
name on any layout change.

iceoryx2 matches a service by the payload's type name, size and alignment: `type_name()` below
is what iceoryx2's Python binding sends for this structure, and it must equal the Rust
`#[type_name(...)]` attribute (`lathe_telemetry::TELEMETRY_TYPE_NAME`).
"""

import ctypes

#: Axes per sample: radial = 0, tangential = 1.
TELEMETRY_AXES = 2
#: Largest Kalman state vector carried per axis.
TELEMETRY_MAX_STATES = 12
#: Layout version (`TelemetrySample.version`).
TELEMETRY_SAMPLE_VERSION = 2
#: The iceoryx2 type name of the payload.
TELEMETRY_TYPE_NAME = "lathe_avc_TelemetrySample_v2"
#: Axis names, indexed like `TelemetrySample.axes`.
AXIS_NAMES = ("radial", "tangential")
#: Controller states (`TelemetrySample.state`), the supervisor's numbering.
STATE_NAMES = {0: "idle", 1: "armed", 2: "running", 3: "faulted", 4: "stopped"}

#: `AxisTelemetry.flags` bits.
FLAG_MEASUREMENT_USED = 1 << 0
FLAG_FORCE_SATURATED = 1 << 1
FLAG_STROKE_LIMITED = 1 << 2
FLAG_PROBE_FAULT = 1 << 3
FLAG_PASSIVE = 1 << 4  # the daemon runs `run --passive` (zero command: a baseline)
FLAG_CHATTER = 1 << 5  # the daemon's detector declares chatter on the axis


def state_name(value):
    """Display name of a wire state value (`unknown(7)` for values this file does not know)."""
    return STATE_NAMES.get(value, f"unknown({value})")


class AxisTelemetry(ctypes.Structure):
    """One axis of a sample (`lathe_telemetry::AxisTelemetry`)."""

    _fields_ = [
        ("measured_m", ctypes.c_double),
        ("states", ctypes.c_double * TELEMETRY_MAX_STATES),
        ("n_states", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("force_lqg_n", ctypes.c_double),
        ("force_p_n", ctypes.c_double),
        ("force_applied_n", ctypes.c_double),
        ("force_limit_n", ctypes.c_double),
        ("estimated_cutting_force_n", ctypes.c_double),
        ("estimated_disturbance_n", ctypes.c_double),
        ("chatter_frequency_hz", ctypes.c_double),
        ("chatter_severity", ctypes.c_double),
        ("chatter_since_ns", ctypes.c_uint64),
    ]


class TelemetrySample(ctypes.Structure):
    """One published control cycle (`lathe_telemetry::TelemetrySample`)."""

    _fields_ = [
        ("sequence", ctypes.c_uint64),
        ("cycle", ctypes.c_uint64),
        ("timestamp_ns", ctypes.c_uint64),
        ("publish_timestamp_ns", ctypes.c_uint64),
        ("run_id", ctypes.c_uint64),
        ("state", ctypes.c_uint32),
        ("fault_code", ctypes.c_uint32),
        ("dropped_samples", ctypes.c_uint64),
        ("missed_deadlines", ctypes.c_uint64),
        ("wake_latency_ns", ctypes.c_uint32),
        ("compute_ns", ctypes.c_uint32),
        ("loop_rate_hz", ctypes.c_double),
        ("version", ctypes.c_uint32),
        ("decimation", ctypes.c_uint32),
        ("spindle_speed_rpm", ctypes.c_double),
        ("axes", AxisTelemetry * TELEMETRY_AXES),
    ]

    @staticmethod
    def type_name():
        """The iceoryx2 type name (iceoryx2's Python binding calls this)."""
        return TELEMETRY_TYPE_NAME

//! `lathe-avc config-template`: a complete, commented configuration, every key with its unit,
//! default and meaning, as TOML that loads.
//!
//! The documentation is data: [`TABLES`] (one entry per table, in file order) and [`KEYS`] (one
//! entry per key). The values printed are those of the embedded default (`configs/sim.toml`)
//! and, for tables it leaves out, of the code's defaults ([`lathe_hal::can::CanConfig`]);
//! optional keys that are absent by default are printed commented out, with an example. To add
//! a key to the schema, add one [`KeyDoc`] line here (and a [`TableDoc`] for a new table): the
//! tests in `tests/config.rs` fail for a serialized key of the schema that has no entry, for an
//! entry that is not in the schema, and for a documented default the code does not have.

use super::load::{ConfigError, EMBEDDED_DEFAULT_NAME, embedded_default};
use std::fmt::Write as _;
use toml::Value;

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
        table: "axes.<axis>.machine_mode",
        array: true,
        complete: true,
        meaning: "truth plant only, repeatable (default none): a machine-structure mode transmitting a narrow-band base force (figure 8)",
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
    table("telemetry", "live telemetry over iceoryx2 shared memory"),
    table(
        "can",
        "the CAN bus of the socketcan backend (the README's protocol section); absent: these defaults",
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

/// Every key, grouped by table in the order of [`TABLES`].
pub const KEYS: &[KeyDoc] = &[
    key(
        "controller.loop_rate_hz",
        "Hz",
        REQUIRED,
        "control and design rate, 1..1e6; >= 3 x the tool-actuator mode and, with socketcan, within the bus budget",
    ),
    key(
        "controller.augmentation",
        "-",
        "\"coupled\"",
        "\"coupled\" (the cutting force acts back on the tool) or \"literal\" (eq. 26 as printed)",
    ),
    absent(
        "include",
        "paths",
        "[\"commission/plant.toml\"]",
        "files whose values replace this file's (what `commission` writes), relative to this file, at most 8; they may not include others",
    ),
    absent(
        "controller.actuation_delay_s",
        "s",
        "30e-6",
        "time from the probe's sampling instant to the force taking effect, 0..4 loop periods, or \"measured\" (CAN, amplifier_apply = \"arrival\": the p99 of sample_to_command_us in calibration_summary_file + the RPDO's wire time + amplifier processing); absent: the backend's (sim 30 us; socketcan one period + amplifier processing at SYNC, or the bus times on arrival); check and design print it with its source",
    ),
    absent(
        "controller.calibration_summary_file",
        "path",
        "\"calibration/summary.json\"",
        "for actuation_delay_s = \"measured\": the `run --summary` JSON of a calibration run on this bus, relative to this file",
    ),
    key(
        "cutting.material",
        "text",
        REQUIRED,
        "workpiece material, for reports",
    ),
    key("cutting.tool", "text", "\"\"", "the tool, for reports"),
    key(
        "cutting.workpiece_diameter_mm",
        "mm",
        REQUIRED,
        "workpiece diameter D, > 0",
    ),
    key(
        "cutting.feed_mm_per_rev",
        "mm/rev",
        REQUIRED,
        "feed per revolution, > 0",
    ),
    key(
        "cutting.depth_of_cut_mm",
        "mm",
        REQUIRED,
        "depth of cut, > 0",
    ),
    key(
        "cutting.spindle_speed_rpm",
        "rev/min",
        REQUIRED,
        "spindle speed, > 0",
    ),
    key(
        "microhardness.mean_hv",
        "HV",
        REQUIRED,
        "population mean mu_a, > 0",
    ),
    key(
        "microhardness.sigma_hv",
        "HV",
        REQUIRED,
        "population standard deviation sigma_a, >= 0",
    ),
    key(
        "microhardness.correlation",
        "-",
        REQUIRED,
        "\"exponential\" rho = exp(-r/L) or \"gaussian\" rho = exp(-(r/L)^2)",
    ),
    key(
        "microhardness.correlation_length_um",
        "µm",
        REQUIRED,
        "correlation length L, > 0",
    ),
    key(
        "microhardness.samples_per_rev",
        "count",
        REQUIRED,
        "samples n_s around the circumference, >= 1; each is held for 60 / (rpm n_s) s",
    ),
    key(
        "axes.<axis>.proportional_gain_N_per_m",
        "N/m",
        REQUIRED,
        "P of figure 7, >= 0 (the paper's 1e6)",
    ),
    absent(
        "axes.<axis>.force_model_file",
        "path",
        "\"radial-force.toml\"",
        "instead of [axes.<axis>.force_model]: a file with its keys (what `identify --out` writes), relative to this file; a regular file of at most 1 MiB",
    ),
    key(
        "axes.<axis>.tool.mass_kg",
        "kg",
        REQUIRED,
        "moving mass m of tool and mount, > 0",
    ),
    key(
        "axes.<axis>.tool.stiffness_N_per_m",
        "N/m",
        REQUIRED,
        "actuator elastic stiffness k_ac, > 0",
    ),
    key(
        "axes.<axis>.tool.damping_N_s_per_m",
        "N s/m",
        REQUIRED,
        "actuator damping b_ac, >= 0",
    ),
    key(
        "axes.<axis>.actuator.stroke_peak_to_peak_m",
        "m",
        REQUIRED,
        "total excursion; end stops at +/- half of it",
    ),
    key(
        "axes.<axis>.actuator.force_limit_N",
        "N",
        REQUIRED,
        "largest force command (saturation), > 0 and at most 1e5 N (above any magnetostrictive actuator); with socketcan at most the RPDO's full scale",
    ),
    key(
        "axes.<axis>.force_model.sample_rate_hz",
        "Hz",
        REQUIRED,
        "rate the model was identified at (resampled to the loop rate, or refused)",
    ),
    key(
        "axes.<axis>.force_model.a",
        "per sample",
        REQUIRED,
        "n x n state matrix (1 <= n <= 9), stable as a discrete model",
    ),
    key(
        "axes.<axis>.force_model.b",
        "per sample",
        REQUIRED,
        "n x 1 input matrix; input: tool displacement, m",
    ),
    key(
        "axes.<axis>.force_model.c",
        "N",
        REQUIRED,
        "1 x n output matrix; output: dynamic cutting force, N",
    ),
    key(
        "axes.<axis>.force_model.d",
        "N/m",
        REQUIRED,
        "1 x 1 feed-through",
    ),
    key(
        "axes.<axis>.force_model.output_scale",
        "-",
        "1.0",
        "factor on the output (the paper prints 1500)",
    ),
    key(
        "axes.<axis>.force_model.static_force_N",
        "N",
        "0.0",
        "mean cutting force at the operating point, >= 0",
    ),
    key(
        "axes.<axis>.force_model.mean_displacement_m",
        "m",
        "0.0",
        "informational, written by `identify`",
    ),
    key(
        "axes.<axis>.probe.range_m",
        "m",
        REQUIRED,
        "+/- measuring range (>= half the stroke); beyond it is a fault",
    ),
    key(
        "axes.<axis>.probe.relative_noise",
        "fraction",
        REQUIRED,
        "uniform noise of +/- this fraction of the reading (the paper's 0.10), 0..0.5",
    ),
    key(
        "axes.<axis>.probe.noise_floor_m",
        "m",
        REQUIRED,
        "RMS of additive Gaussian noise, >= 0",
    ),
    key(
        "axes.<axis>.probe.resolution_m",
        "m",
        "0.0",
        "quantization step, >= 0 (0: none)",
    ),
    key(
        "axes.<axis>.lqg.displacement_weight_per_m2",
        "1/m^2",
        REQUIRED,
        "q_x, >= 0 (q_x or q_v > 0)",
    ),
    key(
        "axes.<axis>.lqg.velocity_weight_s2_per_m2",
        "s^2/m^2",
        "0.0",
        "q_v, >= 0",
    ),
    key(
        "axes.<axis>.lqg.cutting_force_weight_per_N2",
        "1/N^2",
        "0.0",
        "q_f on eq. 26's force output, >= 0",
    ),
    key(
        "axes.<axis>.lqg.control_force_weight_per_N2",
        "1/N^2",
        REQUIRED,
        "r, > 0",
    ),
    key(
        "axes.<axis>.lqg.intersample_cost",
        "bool",
        "false",
        "weight the displacement over the whole tick (q_x / T int x^2 dt, the delay's pieces included), not only at the samples",
    ),
    key(
        "axes.<axis>.lqg.process_noise_force_N",
        "N",
        REQUIRED,
        "RMS of the white force noise per tick the filter assumes, >= 0",
    ),
    key(
        "axes.<axis>.lqg.measurement_noise_m",
        "m",
        REQUIRED,
        "RMS of the probe noise the filter assumes, > 0",
    ),
    key(
        "axes.<axis>.disturbance_model.source",
        "text",
        "\"\"",
        "where the values came from (disturbance-fit writes it)",
    ),
    absent(
        "axes.<axis>.disturbance_model.hardness_time_constant_s",
        "s",
        "1.36e-4",
        "correlation time of the random hardness force (section 2), > 0; with hardness_force_rms_N adds a Gauss-Markov state",
    ),
    absent(
        "axes.<axis>.disturbance_model.hardness_force_rms_N",
        "N",
        "0.04",
        "its stationary RMS, > 0",
    ),
    absent(
        "axes.<axis>.disturbance_model.bias_drift_N_per_sqrt_s",
        "N/sqrt(s)",
        "0.5",
        "adds an integrating bias force state (the mean deflection goes to zero); its random-walk intensity, > 0",
    ),
    key(
        "axes.<axis>.disturbance_model.resonator.frequency_hz",
        "Hz",
        REQUIRED,
        "natural frequency of a narrow-band force (a machine mode), below 0.9 x Nyquist",
    ),
    key(
        "axes.<axis>.disturbance_model.resonator.damping_ratio",
        "-",
        REQUIRED,
        "damping ratio of its shaping filter, 1e-4..1 (wider than the mode's tolerates a frequency error)",
    ),
    key(
        "axes.<axis>.disturbance_model.resonator.force_rms_N",
        "N",
        REQUIRED,
        "stationary RMS of the force, > 0",
    ),
    key(
        "axes.<axis>.machine_mode.frequency_hz",
        "Hz",
        REQUIRED,
        "natural frequency, below Nyquist",
    ),
    key(
        "axes.<axis>.machine_mode.damping_ratio",
        "-",
        REQUIRED,
        "damping ratio, 1e-6..1",
    ),
    key(
        "axes.<axis>.machine_mode.force_rms_N",
        "N",
        REQUIRED,
        "RMS of the force it transmits, >= 0",
    ),
    key(
        "sim.oversample",
        "steps/tick",
        "4",
        "truth-plant integration steps per control tick, 1..64",
    ),
    key(
        "sim.seed",
        "-",
        "1",
        "seed of every random source (same seed, same bits)",
    ),
    key(
        "sim.cutting_force_feedback",
        "bool",
        "true",
        "the dynamic cutting force acts back on the tool",
    ),
    key(
        "sim.stiffness_factor",
        "-",
        "1.0",
        "truth / model stiffness (mismatch studies), 0.1..10",
    ),
    key("sim.mass_factor", "-", "1.0", "truth / model mass, 0.1..10"),
    key(
        "sim.probe_noise_factor",
        "-",
        "1.0",
        "truth / configured probe noise floor (mismatch studies), 0..100",
    ),
    key(
        "sim.idle_vibration_factor",
        "-",
        "0.1",
        "the machine modes' force with the spindle stopped (commission), as a fraction of the cut's, 0..1",
    ),
    absent(
        "sim.actuation_delay_s",
        "s",
        "45e-6",
        "the truth's sample-to-actuation delay, 0..4 loop periods; absent: the controller's (set it apart to test a mismatch)",
    ),
    key(
        "hal.backend",
        "-",
        "\"sim\"",
        "\"sim\" (the simulated lathe, in lockstep with the loop) or \"socketcan\"",
    ),
    key(
        "realtime.priority",
        "-",
        "80",
        "SCHED_FIFO priority of the control thread, 1..99",
    ),
    absent(
        "realtime.cpu",
        "CPU",
        "1",
        "pin the control thread to this CPU (absent: not pinned); one the process may not run on fails real time",
    ),
    key(
        "realtime.lock_memory",
        "bool",
        "true",
        "mlockall before the loop",
    ),
    key(
        "realtime.require_realtime",
        "bool",
        "false",
        "refuse to run without SCHED_FIFO, locked memory and, with cpu, the pinning",
    ),
    key(
        "supervisor.probe_stale_cycles",
        "cycles",
        "5",
        "no fresh probe reading for this many cycles in a row: fault",
    ),
    key(
        "supervisor.probe_stuck_cycles",
        "cycles",
        "200",
        "identical probe readings for this many cycles in a row: fault",
    ),
    key(
        "supervisor.limit_exceeded_cycles",
        "cycles",
        "1000",
        "at the force or stroke limit for this many cycles in a row: fault",
    ),
    key(
        "supervisor.missed_deadline_streak",
        "cycles",
        "50",
        "missed deadlines in this many cycles in a row: fault",
    ),
    key(
        "supervisor.vibration_limit_m",
        "m RMS",
        "1e-6",
        "while the law drives: the probe's dynamic RMS over the window above this is a fault (0 = off)",
    ),
    key(
        "supervisor.vibration_window_cycles",
        "cycles",
        "1000",
        "time constant of the vibration check's running mean and RMS",
    ),
    key(
        "telemetry.enabled",
        "bool",
        "true",
        "publish telemetry over iceoryx2",
    ),
    key(
        "telemetry.service_name",
        "text",
        "\"lathe-avc/telemetry\"",
        "the iceoryx2 service name (events on <name>/events)",
    ),
    key(
        "telemetry.decimation",
        "-",
        "1",
        "publish every n-th cycle, >= 1",
    ),
    key(
        "telemetry.ring_capacity",
        "samples",
        "16384",
        "samples buffered between the control thread and the publisher, 16..4194304",
    ),
    key("can.interface", "text", "\"can0\"", "SocketCAN interface"),
    key(
        "can.fd",
        "bool",
        "false",
        "CAN FD frames with bit-rate switch; selects the *_fd layouts",
    ),
    key(
        "can.bitrate_bit_per_s",
        "bit/s",
        "1000000",
        "nominal (arbitration) bit rate, 1..=1000000",
    ),
    key(
        "can.data_bitrate_bit_per_s",
        "bit/s",
        "5000000",
        "FD data-phase bit rate, bitrate_bit_per_s..=16000000",
    ),
    key(
        "can.max_bus_load_fraction",
        "fraction",
        "0.5",
        "highest bus load the control cycle may take",
    ),
    key("can.nmt_cob_id", "COB-ID", "0x000", "NMT commands"),
    key("can.sync_cob_id", "COB-ID", "0x080", "SYNC"),
    key(
        "can.sync_counter_overflow",
        "count",
        "0",
        "0: no SYNC counter; 2..=240: a counter 1..=this value",
    ),
    key(
        "can.emcy_cob_id_base",
        "COB-ID",
        "0x080",
        "EMCY id = this + node id",
    ),
    key(
        "can.heartbeat_cob_id_base",
        "COB-ID",
        "0x700",
        "heartbeat id = this + node id",
    ),
    key(
        "can.probe_node_id",
        "node id",
        "0x010",
        "the displacement probe, 1..=127",
    ),
    key(
        "can.amplifier_node_id",
        "node id",
        "0x020",
        "the actuator amplifier, 1..=127, not the probe's",
    ),
    absent(
        "can.tpdo_cob_id",
        "COB-ID",
        "0x190",
        "the probe sample (absent: 0x180 + probe_node_id)",
    ),
    absent(
        "can.rpdo_cob_id",
        "COB-ID",
        "0x220",
        "the force command (absent: 0x200 + amplifier_node_id)",
    ),
    key(
        "can.tpdo_timeout_us",
        "µs",
        "500",
        "wait for the TPDO after SYNC: at least SYNC + TPDO on the wire, less than a loop period",
    ),
    key(
        "can.heartbeat_period_ms",
        "ms",
        "100",
        "heartbeat producer time of the nodes",
    ),
    key(
        "can.heartbeat_timeout_ms",
        "ms",
        "300",
        "heartbeat consumer time, above the period",
    ),
    key(
        "can.required_displacement_range_m",
        "m",
        "0.001",
        "the TPDO scaling must reach +/- this",
    ),
    key(
        "can.required_force_range_n",
        "N",
        "365.0",
        "the RPDO scaling must reach +/- this",
    ),
    key(
        "can.emulated_bus",
        "bool",
        "false",
        "only for a bus inside a software-emulated machine (the VM test): the TPDO timeout may exceed the loop period; refused with require_realtime",
    ),
    key(
        "can.time_dilation",
        "-",
        "1",
        "only with emulated_bus: the CAN clocks (the probe's sampling clock, TPDO windows, timeouts, receive timestamps) of the daemon and of can-device run this many times slower than the wall clock, so that a software-emulated machine keeps a probe-timed cycle's timing; 1..=1000, 1 = real time",
    ),
    key(
        "can.amplifier_apply",
        "-",
        "\"sync\"",
        "when the amplifier applies a command: \"sync\" (latched, at the next SYNC, as CiA 402 cyclic synchronous drives) or \"arrival\"",
    ),
    key(
        "can.amplifier_processing_us",
        "us",
        "20",
        "the amplifier's time from taking a command to the force, 0..10000",
    ),
    key(
        "can.compute_allowance_us",
        "us",
        "50",
        "the daemon's time from the TPDO's arrival to the RPDO (kernel, wake, law), for the delay model in arrival mode, 0..10000",
    ),
    key(
        "can.amplifier_rpdo_timeout_us",
        "us",
        "2000",
        "the amplifier's RPDO timeout: with no RPDO for this long it outputs zero force and sends EMCY 0x8250; at least two loop periods, at most 100000 (unless emulated_bus)",
    ),
    key(
        "can.cycle",
        "-",
        "\"sync\"",
        "what starts a cycle: \"sync\" (the daemon's SYNC, the probe samples on it: SYNC + TPDO + RPDO) or \"probe\" (the probe samples on its own clock and sends its TPDO unprompted: TPDO + RPDO; needs amplifier_apply = \"arrival\")",
    ),
    key(
        "can.probe_late_fraction",
        "fraction of the period",
        "0.25",
        "probe cycle: a TPDO later than this after it was due is a missed cycle (readings not fresh), 0..1",
    ),
    key(
        "can.probe_early_fraction",
        "fraction of the period",
        "0.25",
        "probe cycle: a TPDO earlier than this before it was due is a fault, 0..1, late + early < 1",
    ),
    key(
        "can.probe_drift_tolerance_ppm",
        "ppm",
        "1000.0",
        "probe cycle: the probe's period (measured over 512 cycles) may differ from the loop period by this much; beyond it is a fault",
    ),
    key(
        "can.probe_lost_cycles",
        "cycles",
        "3",
        "probe cycle: this many missed cycles in a row is the loss of the probe's clock (a fault)",
    ),
    key(
        "can.tpdo_classic.len_byte",
        "bytes",
        "8",
        "data length of the frame, at most 8",
    ),
    key(
        "can.tpdo_classic.displacement_offset_byte",
        "bytes",
        "[0, 3]",
        "offsets of the x (radial) and y (tangential) displacement",
    ),
    key(
        "can.tpdo_classic.displacement_width_byte",
        "bytes",
        "3",
        "width of each signed little-endian displacement, 1..=4",
    ),
    key(
        "can.tpdo_classic.displacement_lsb_m",
        "m",
        "1e-9",
        "displacement per count",
    ),
    key(
        "can.tpdo_classic.status_offset_byte",
        "bytes",
        "6",
        "offset of the status/counter byte",
    ),
    key(
        "can.tpdo_fd.len_byte",
        "bytes",
        "12",
        "data length of the frame, a CAN FD length",
    ),
    key(
        "can.tpdo_fd.displacement_offset_byte",
        "bytes",
        "[0, 4]",
        "offsets of the x and y displacement",
    ),
    key(
        "can.tpdo_fd.displacement_width_byte",
        "bytes",
        "4",
        "width of each displacement, 1..=4",
    ),
    key(
        "can.tpdo_fd.displacement_lsb_m",
        "m",
        "1e-9",
        "displacement per count",
    ),
    key(
        "can.tpdo_fd.status_offset_byte",
        "bytes",
        "8",
        "offset of the status/counter byte",
    ),
    key(
        "can.rpdo_classic.len_byte",
        "bytes",
        "5",
        "data length of the frame, at most 8",
    ),
    key(
        "can.rpdo_classic.force_offset_byte",
        "bytes",
        "[0, 2]",
        "offsets of the x and y force command",
    ),
    key(
        "can.rpdo_classic.force_width_byte",
        "bytes",
        "2",
        "width of each signed little-endian force, 1..=4",
    ),
    key(
        "can.rpdo_classic.force_lsb_n",
        "N",
        "0.02",
        "force per count",
    ),
    key(
        "can.rpdo_classic.control_offset_byte",
        "bytes",
        "4",
        "offset of the control/counter byte",
    ),
    key(
        "can.rpdo_fd.len_byte",
        "bytes",
        "12",
        "data length of the frame, a CAN FD length",
    ),
    key(
        "can.rpdo_fd.force_offset_byte",
        "bytes",
        "[0, 4]",
        "offsets of the x and y force command",
    ),
    key(
        "can.rpdo_fd.force_width_byte",
        "bytes",
        "4",
        "width of each force, 1..=4",
    ),
    key("can.rpdo_fd.force_lsb_n", "N", "0.001", "force per count"),
    key(
        "can.rpdo_fd.control_offset_byte",
        "bytes",
        "8",
        "offset of the control/counter byte",
    ),
];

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
# _kg ...); unknown keys are refused. The README's configuration reference has the details.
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

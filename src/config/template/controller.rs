//! The keys of `[controller]`, the top-level `include`, `[cutting]` and `[microhardness]`: the
//! loop and the operation.

use super::{KeyDoc, REQUIRED, absent, key};

/// This section's keys, in file order.
pub(super) const KEYS: &[KeyDoc] = &[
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
        "cutting.overlap_factor",
        "-",
        "1.0",
        "mu of the regenerative chip thickness h0 + x(t) - mu x(t - T), 0..1: 0 no overlap, 1 each revolution cuts the whole surface the last one left (plunge, face and orthogonal turning: the worst case)",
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
];

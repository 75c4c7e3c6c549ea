//! The keys of `[sim]`, `[hal]`, `[realtime]`, `[supervisor]`, `[telemetry]` and `[gateway]`: the truth
//! plant and the daemon.

use super::{KeyDoc, absent, key};

/// This section's keys, in file order.
pub(super) const KEYS: &[KeyDoc] = &[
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
    key(
        "gateway.endpoint",
        "text",
        "\"opc.tcp://0.0.0.0:4840\"",
        "where the OPC UA gateway listens, opc.tcp://HOST:PORT (`gateway --endpoint` overrides)",
    ),
    key(
        "gateway.pki_dir",
        "path",
        "\"/var/lib/lathe-avc/gateway/pki\"",
        "the gateway's OPC UA PKI: own certificate generated on first start; clients trusted from trusted/certs/, unknown ones land in rejected/certs/",
    ),
    key(
        "gateway.state_dir",
        "path",
        "\"/var/lib/lathe-avc/gateway\"",
        "where the gateway keeps the last passive baseline across restarts (`gateway --state-dir` overrides)",
    ),
    absent(
        "gateway.users_file",
        "path",
        "\"/etc/lathe-avc/gateway-users\"",
        "the operators' file: NAME ROLE PBKDF2-HASH lines (`gateway-user add`), mode 0600 or 0640, refused when others may read it; absent: nobody may call the methods",
    ),
    key(
        "gateway.allow_insecure_none",
        "bool",
        "false",
        "also offer the None security policy (no signing, no encryption; anonymous reads only)",
    ),
    key(
        "gateway.trust_all_client_certificates",
        "bool",
        "false",
        "trust every client certificate (commissioning only; otherwise copy a client's certificate from rejected/certs/ to trusted/certs/)",
    ),
    key(
        "gateway.offline_timeout_s",
        "s",
        "1.0",
        "no telemetry sample for this long: Online = false, State = offline, > 0.1",
    ),
];

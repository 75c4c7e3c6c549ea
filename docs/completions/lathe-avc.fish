# Print an optspec for argparse to handle cmd's options that are independent of any subcommand.
function __fish_lathe_avc_global_optspecs
    string join \n h/help V/version
end

function __fish_lathe_avc_needs_command
    # Figure out if the current invocation already has a command.
    set -l cmd (commandline -opc)
    set -e cmd[1]
    argparse -s (__fish_lathe_avc_global_optspecs) -- $cmd 2>/dev/null
    or return
    if set -q argv[1]
        # Also print the command, so this can be used to figure out what it is.
        echo $argv[1]
        return 1
    end
    return 0
end

function __fish_lathe_avc_using_subcommand
    set -l cmd (__fish_lathe_avc_needs_command)
    test -z "$cmd"
    and return 1
    contains -- $cmd[1] $argv
end

complete -c lathe-avc -n "__fish_lathe_avc_needs_command" -s h -l help -d 'Print help'
complete -c lathe-avc -n "__fish_lathe_avc_needs_command" -s V -l version -d 'Print version'
complete -c lathe-avc -n "__fish_lathe_avc_needs_command" -f -a "can-device" -d 'Emulate the CAN probe and amplifier nodes over the simulated lathe (lockstep on SYNC), with fault modes, for testing the daemon\'s SocketCAN backend'
complete -c lathe-avc -n "__fish_lathe_avc_needs_command" -f -a "can-conformance" -d 'Check a CAN device (probe and amplifier nodes) against the protocol\'s "What a device must do": plays the daemon\'s side and prints a pass/fail table; exits 1 on a failed MUST'
complete -c lathe-avc -n "__fish_lathe_avc_needs_command" -f -a "check" -d 'Check a configuration as `run` would before starting (the design and its mismatch screen included) and print what it describes'
complete -c lathe-avc -n "__fish_lathe_avc_needs_command" -f -a "commission" -d 'Commission the machine: excite the tool through the HAL (the supervisor armed), fit m, k, b and the actuation delay per axis, measure the probe\'s noise floor and, from a passive record, the disturbance modes; write plant.toml (to include), report.json and figures. On SocketCAN only with --spindle-stopped'
complete -c lathe-avc -n "__fish_lathe_avc_needs_command" -f -a "config-template" -d 'Print a complete, commented configuration template: every key with its unit, default and meaning, as TOML that loads (the embedded default\'s values)'
complete -c lathe-avc -n "__fish_lathe_avc_needs_command" -f -a "design" -d 'Design the P-LQG controller: augmented model, K_R, M, poles, margins, the mismatch screen and the predicted reduction per axis. Exits non-zero when a screen point is unstable (unless --allow-fragile)'
complete -c lathe-avc -n "__fish_lathe_avc_needs_command" -f -a "plan" -d 'Plan the loop rate of the CAN bus: for both cycle modes (sync, probe) the rates the bus carries within can.max_bus_load_fraction, with the bus load, the sample-to-actuation delay, the predicted reduction per axis and the mismatch screen\'s worst case; names the best'
complete -c lathe-avc -n "__fish_lathe_avc_needs_command" -f -a "disturbance-fit" -d 'Fill a disturbance-model section from a recorded passive probe signal (a simulate trace or a monitor CSV): the narrow-band modes of its spectrum, fitted as resonator forces, and the hardness and bias states from the configuration'
complete -c lathe-avc -n "__fish_lathe_avc_needs_command" -f -a "dare" -d 'Solve one discrete algebraic Riccati equation given as JSON (A, B, Q, R, optional S, each a list of rows): prints X, K, the closed-loop eigenvalues and the residual'
complete -c lathe-avc -n "__fish_lathe_avc_needs_command" -f -a "lobes" -d 'The stability lobes per axis: the chatter-free depth of cut over spindle speed for the passive tool and with the P-LQG loop closed, and the configured cut\'s margin; figures, JSON and the compliances as FRF files'
complete -c lathe-avc -n "__fish_lathe_avc_needs_command" -f -a "microhardness" -d 'The sample mean variance of section 2 (eq. 17) for a set of cutting conditions, and the cutting-force scatter it causes'
complete -c lathe-avc -n "__fish_lathe_avc_needs_command" -f -a "run" -d 'Run the controller daemon (the simulated lathe by default)'
complete -c lathe-avc -n "__fish_lathe_avc_needs_command" -f -a "simulate" -d 'Run the study of section 6 on the simulated lathe: passive vs controlled tool'
complete -c lathe-avc -n "__fish_lathe_avc_needs_command" -f -a "identify" -d 'Identify the cutting-force model from a force-displacement record (section 3: ARX, NARX, Hammerstein-Wiener, state space), compare the fits (figure 3) and write the linearized model (eq. 28) for `force_model_file`'
complete -c lathe-avc -n "__fish_lathe_avc_needs_command" -f -a "experiment" -d 'Write a virtual orthogonal-cutting record with a known truth (Kienzle force law, tool-actuator dynamics, optional regeneration), to try `identify` without a lathe'
complete -c lathe-avc -n "__fish_lathe_avc_needs_command" -f -a "monitor" -d 'Watch the daemon\'s live telemetry: a scope on a terminal, or JSON/CSV/status lines'
complete -c lathe-avc -n "__fish_lathe_avc_needs_command" -f -a "gateway" -d 'The OPC UA gateway for the shop floor: subscribes to the daemon\'s telemetry and serves the machine\'s state, windowed vibration figures, chatter episodes, loop health, configuration and a recommended spindle speed, with the operator methods ResetFault, RequestStop and SetSpindleSpeed (a separate process, never on the real-time path; docs/src/opcua.md)'
complete -c lathe-avc -n "__fish_lathe_avc_needs_command" -f -a "gateway-user" -d 'Manage the gateway\'s operators\' file (salted password hashes): `gateway-user add NAME`'
complete -c lathe-avc -n "__fish_lathe_avc_needs_command" -f -a "generate-docs" -d 'Write the manual pages (DIR/man: lathe-avc.1 and one page per subcommand), the bash, zsh and fish completions (DIR/completions) and the user guide\'s command and configuration-key references (DIR/src/reference), from this command line\'s definition and the configuration schema. The repository keeps them in docs/ (`generate-docs --out docs`); the Debian package installs the pages and completions'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-device" -l iface -d 'SocketCAN interface to play the nodes on (replaces the config\'s can.interface)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-device" -s c -l config -d 'Configuration file (TOML). Without it, the embedded default (the simulated lathe, configs/sim.toml) is used' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-device" -l realtime-priority -d 'Run the emulator under SCHED_FIFO at this priority (1-99). It stands for the nodes\' own hardware, which the daemon\'s real-time thread never delays: where both share a machine (the CAN VM test), give it a priority above the daemon\'s `realtime.priority`. When the system refuses, it says so and runs as it is' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-device" -l seed -d 'Seed of the simulated plant (default: the config\'s sim.seed)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-device" -l silent-after -d 'After answering N SYNCs both nodes fall silent: no TPDO, no heartbeat' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-device" -l stale-counter-after -d 'After N SYNCs the probe repeats its last TPDO counter (stale data)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-device" -l bus-off-after -d 'After N SYNCs: an error frame with the bus-off class (an EMCY if the interface refuses error frames), then silence' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-device" -l emcy-after -d 'After N SYNCs the amplifier sends an EMCY (0x2310, output over-current) and carries on' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-device" -l heartbeat-loss-after -d 'After N SYNCs the amplifier\'s heartbeat stops (its PDOs go on)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-device" -l enobufs-after -d 'After answering N SYNCs, make the daemon\'s interface (--enobufs-iface) drop every frame it sends, so its next write fails with ENOBUFS: sets the limit of the pfifo qdisc on IFACE to 0 with `tc` (needs root and iproute2; add the pfifo beforehand, `tc qdisc add dev IFACE root pfifo limit 100`). Use a vxcan pair: the daemon on one end, this emulator on the other, whose frames still get through' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-device" -l enobufs-iface -d 'The daemon\'s interface for --enobufs-after' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-device" -l sensor-fault-after -d 'After N SYNCs the probe sets its sensor-fault bit (both readings invalid) in every TPDO' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-device" -l spoof-tpdo-after -d 'At SYNC N a third node sends a spoofed TPDO (the right next counter, radial +20 µm) just before the probe\'s real answer' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-device" -l foreign-sync-after -d 'From SYNC N on a third node sends a SYNC of its own after each SYNC answered (a second SYNC source; the emulated probe does not answer it)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-device" -l nmt-reset-amplifier-after -d 'At SYNC N a third node sends NMT reset node to the amplifier, which reboots (zero force, boot-up heartbeat, pre-operational)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-device" -l probe-drift-ppm -d 'Probe-timed cycle (`can.cycle = "probe"`): the probe\'s sampling clock runs this many ppm off the loop period (positive: slower), finite, within +/- 100000' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-device" -l probe-clock-stop-after -d 'Probe-timed cycle: after sample N the probe\'s clock stops (no more TPDOs; heartbeats go on): the loss of the probe clock' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-device" -l duplicate-tpdo-after -d 'Probe-timed cycle: sample N\'s TPDO goes out twice' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-device" -l early-tpdo-after -d 'Probe-timed cycle: the sample after N comes half a period early' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-device" -l duration-s -l duration -d 'Stop by itself after this many seconds, finite and > 0 (default: until SIGINT/SIGTERM). `--duration` is the old spelling' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-device" -l summary -d 'Write a JSON summary at the end: frames, faults shown, the last command, the true displacement RMS, SYNC timing' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-device" -l trace -d 'Write the true tool displacement of every tick as CSV (tick, radial m, tangential m)' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-device" -l depth-ramp-mm -d 'Cut a depth growing linearly from A to B mm over --ramp-s of the plant\'s time (its ticks, one per SYNC, not the wall clock), then B: the depth-ramp experiment of `run --depth-ramp-mm` played by the nodes, for a daemon\'s chatter detector over the bus' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-device" -l ramp-s -d 'The length of --depth-ramp-mm in the plant\'s time, s (finite, > 0)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-device" -l spindle-stopped -d 'Play the machine with the spindle stopped and the tool out of the cut (no cutting force, the machine modes at `sim.idle_vibration_factor`): what `commission --spindle-stopped` meets on the real lathe'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-device" -s h -l help -d 'Print help'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-device" -s V -l version -d 'Print version'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-conformance" -l iface -d 'SocketCAN interface the device is on (replaces the config\'s can.interface)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-conformance" -s c -l config -d 'Configuration file (TOML). Without it, the embedded default (the simulated lathe, configs/sim.toml) is used' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-conformance" -l json -d 'Print the results as JSON instead of a table'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-conformance" -s h -l help -d 'Print help'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand can-conformance" -s V -l version -d 'Print version'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand check" -s c -l config -d 'Configuration file (TOML). Without it, the embedded default (the simulated lathe, configs/sim.toml) is used' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand check" -s h -l help -d 'Print help'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand check" -s V -l version -d 'Print version'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand commission" -s c -l config -d 'Configuration file (TOML). Without it, the embedded default (the simulated lathe, configs/sim.toml) is used' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand commission" -l out -d 'Directory for plant.toml, report.json and the figures (created when missing; checked before anything moves)' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand commission" -l axis -d 'Which axes to excite and fit' -r -f -a "radial\t'x, depth of cut, only'
tangential\t'y, cutting direction, only'
both\t'Both at once (interleaved lines: one run measures both)'"
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand commission" -l amplitude-n -d 'Peak excitation force per axis, N (default a quarter of the force limit; never above it). The stroke bound may lower it: the plan keeps the predicted displacement within half the stroke guard' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand commission" -l duration-s -l duration -d 'Measured excitation time, s (rounded to whole periods of the multisine; default 8 periods). `--duration` is the same' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand commission" -l passive-record -d 'A passive record for the disturbance model: SECONDS of cutting with the controller off (the simulated backend), or a FILE recorded earlier on the machine (`monitor --csv` of a cut under `run --passive`, or a `simulate` traces-radial.csv)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand commission" -l sim-fault -d 'Inject a fault into the simulated backend (as `run --sim-fault`), e.g. `dropout:radial@30000`: rehearses the abort (zero force, the partial record kept). The cycles count over the whole commissioning: with `--closed-loop`, the closed-loop run\'s follow the open-loop run\'s' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand commission" -l spindle-stopped -d 'Confirm that the spindle is stopped and the tool out of the cut. Required on the SocketCAN backend: commissioning excites the tool'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand commission" -l closed-loop -d 'After the open-loop run, run the configuration\'s P-LQG law (a design `run` accepts) with the multisine added to its command and measure the controlled tool\'s compliance (report.json\'s `closed_loop`, `closed-loop-<axis>` figures); the same safety rules'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand commission" -l json -d 'Print report.json to stdout instead of the text summary'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand commission" -s h -l help -d 'Print help (see more with \'--help\')'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand commission" -s V -l version -d 'Print version'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand config-template" -s h -l help -d 'Print help'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand config-template" -s V -l version -d 'Print version'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand design" -s c -l config -d 'Configuration file (TOML). Without it, the embedded default (the simulated lathe, configs/sim.toml) is used' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand design" -l plot -d 'Draw per axis the loop\'s Bode plot with |S| and |T|, and its Nyquist plot, with the margins marked, into DIR (created when missing): `loop-<axis>` and `nyquist-<axis>`, PNG and SVG' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand design" -l json -d 'Print JSON instead of text: the law exactly as the daemon runs it'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand design" -l allow-fragile -d 'Report a design that is unstable somewhere on the mismatch screen without failing (for studies; `run` refuses such a design)'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand design" -s h -l help -d 'Print help'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand design" -s V -l version -d 'Print version'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand plan" -s c -l config -d 'Configuration file (TOML). Without it, the embedded default (the simulated lathe, configs/sim.toml) is used' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand plan" -l step-hz -d 'Step between candidate rates, Hz (each mode\'s highest rate is a candidate too)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand plan" -l json -d 'Print JSON instead of text'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand plan" -s h -l help -d 'Print help'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand plan" -s V -l version -d 'Print version'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand disturbance-fit" -s c -l config -d 'Configuration file (TOML). Without it, the embedded default (the simulated lathe, configs/sim.toml) is used' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand disturbance-fit" -l record -d 'The record: a CSV with a time column (`time_s`, or `timestamp_ns` as `monitor --csv` writes) and the probe\'s displacement in m (see --column)' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand disturbance-fit" -l axis -d 'The axis the record is of' -r -f -a "radial\t'x, depth of cut'
tangential\t'y, cutting direction'"
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand disturbance-fit" -l column -d 'The displacement column (default: `measured_open_m` of a simulate trace, else `<axis>_measured_m` of a monitor record)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand disturbance-fit" -l max-modes -d 'Most resonators kept (the controller takes at most 6)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand disturbance-fit" -l min-prominence-db -d 'Least height of a peak above the spectrum\'s baseline, dB' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand disturbance-fit" -l min-damping -d 'The damping the controller\'s resonators get at least (a wider model than the mode keeps the filter robust to a frequency error; the fitted value is reported beside it)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand disturbance-fit" -l bias-drift-n-per-sqrt-s -d 'Drift intensity of the bias state written, N/sqrt(s)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand disturbance-fit" -l out -d 'Write the TOML fragment here too (it is always printed)' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand disturbance-fit" -l plot -d 'Draw the displacement PSD with the modes marked: STEM.png and STEM.svg' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand disturbance-fit" -l json -d 'Print the fit as JSON instead of the fragment'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand disturbance-fit" -s h -l help -d 'Print help (see more with \'--help\')'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand disturbance-fit" -s V -l version -d 'Print version'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand dare" -l input -d 'The problem, in the format of the cases in dare_cases.json' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand dare" -l json -d 'Print JSON instead of text'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand dare" -s h -l help -d 'Print help'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand dare" -s V -l version -d 'Print version'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand lobes" -s c -l config -d 'Configuration file (TOML). Without it, the embedded default (the simulated lathe, configs/sim.toml) is used' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand lobes" -l frf -d 'Take the compliances from a commissioned machine: `commission`\'s report.json (the probe\'s FRF as the edge\'s compliance; the controlled one measured with `commission --closed-loop`, else the configuration\'s law on the measured plant)' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand lobes" -l overlap -d 'The overlap factor mu, 0..1 (default: `cutting.overlap_factor`)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand lobes" -l speeds-rpm -d 'The spindle speeds, FIRST:LAST in rev/min' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand lobes" -l points -d 'Speeds in the grid (evenly spaced, at least 2)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand lobes" -l check-speeds-rpm -d 'The speeds of --time-domain, rev/min, comma-separated' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand lobes" -l ramp-s -d 'How long each ramp of --detection grows, s: the slower the ramp, the slower chatter grows just past the limit, and the later any detector can see it' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand lobes" -l lead-in-s -d 'How long each ramp of --detection cuts its start depth first, s: a steady lead-in over which the detector learns the stable cut (it arms 2.5 s after the start), so that a short ramp can be cut' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand lobes" -l false-alarms-s -d 'With --truth: cut stably at 0.8 times the cut\'s limit (the lower axis\'s; with a wandering spindle, the least over the speeds it wanders through) for SECONDS at each of --quiet-speeds-rpm, passive and controlled, and count the detector\'s episodes (each a false alarm); each run also reports the speed the detector took the spindle\'s harmonics out at by its end, and when and how often it refined it. An hour of one run takes about a minute' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand lobes" -l quiet-speeds-rpm -d 'The speeds of --false-alarms-s, rev/min, comma-separated' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand lobes" -l seed -d 'Seed of the disturbances (microhardness, machine modes, probe noise) in --detection and --false-alarms-s (needs one of them): another seed is another workpiece' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand lobes" -l detector-speed-error -d 'The detector is told the spindle speed this fraction off in --detection and --false-alarms-s (needs one of them; 0.05: 5 % fast, as a CNC\'s word can be), -0.3..0.3' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand lobes" -l episodes -d 'Mark the chatter episodes of a run summary (`run --summary FILE`: each episode\'s speed and depth) on the lobes, so that a shop sees its measured cuts beside the prediction' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand lobes" -l out -d 'Write lobes.json, the figures (lobes.png, lobes.svg) and each axis\'s compliance as a tab-separated FRF (`frf-<axis>-<state>.tsv`: frequency Hz, real and imaginary m/N) into DIR (created when missing)' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand lobes" -l truth -d 'Take the tool from the simulated lathe\'s truth (the `[sim]` mismatch factors, the tool modes, the actuator\'s hysteresis and the truth\'s delay) instead of the design model; where its spindle\'s speed wanders (`sim.spindle_speed_wander`), also the depths it can cut: at each speed the least limit over the speeds it wanders through (`wander`, and two more curves on the figure)'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand lobes" -l screen -d 'Also the least chatter-free depths at every point of the design\'s mismatch screen (the law on each perturbed truth; not with --frf, whose tool is the measured one)'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand lobes" -l time-domain -d 'With --truth: cut the simulated lathe at 0.9 and 1.1 times the limit at each of --check-speeds-rpm, passive (20 s) and controlled (5 s), both axes, and report whether it chattered (marked on the figure): where the simulated lathe starts to chatter against the lobes'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand lobes" -l detection -d 'With --truth: ramp each axis\'s depth from 0.5 to 1.5 times its limit (with a wandering spindle, the least over the speeds it wanders through) at each of --check-speeds-rpm, passive and controlled (over --ramp-s, after --lead-in-s at the start depth), the online chatter detector (`[chatter]`) on the probe: where the truth started to chatter against the lobes, and how late the detector told (marked on the figure)'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand lobes" -l json -d 'Print JSON instead of text'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand lobes" -s h -l help -d 'Print help'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand lobes" -s V -l version -d 'Print version'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand microhardness" -s c -l config -d 'Configuration file (TOML). Without it, the embedded default (the simulated lathe, configs/sim.toml) is used' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand microhardness" -l diameter-mm -d 'Workpiece diameter D, mm (default: cutting.workpiece_diameter_mm)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand microhardness" -l feed-mm -d 'Feed f, mm per revolution (default: cutting.feed_mm_per_rev)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand microhardness" -l depth-mm -d 'Depth of cut d, mm (default: cutting.depth_of_cut_mm)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand microhardness" -l samples-per-rev -d 'Samples per revolution n_s (default: microhardness.samples_per_rev)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand microhardness" -l correlation -d 'Correlation coefficient function rho(r): exponential or gaussian (default: microhardness.correlation)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand microhardness" -l correlation-length-um -d 'Correlation length L, µm (default: microhardness.correlation_length_um)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand microhardness" -l sigma-hv -d 'Population standard deviation sigma_a, HV (gives sigma_s in HV; default: microhardness.sigma_hv)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand microhardness" -l mean-hv -d 'Population mean mu_a, HV (with sigma_a: the relative force variation; default: microhardness.mean_hv)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand microhardness" -l static-force-n -d 'Static cutting force, N (gives the force standard deviation in N; no default: the configuration has one per axis)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand microhardness" -l spindle-rpm -d 'Spindle speed, rev/min (gives the time one sample is under the tool; default: cutting.spindle_speed_rpm)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand microhardness" -l json -d 'Print JSON instead of text'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand microhardness" -s h -l help -d 'Print help'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand microhardness" -s V -l version -d 'Print version'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand run" -s c -l config -d 'Configuration file (TOML). Without it, the embedded default (the simulated lathe, configs/sim.toml) is used' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand run" -l duration-s -l duration -d 'Stop by itself after this many seconds, finite and > 0 (default: run until SIGINT/SIGTERM). `--duration` is the old spelling' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand run" -l summary -d 'Write a JSON summary (cycles, deadlines, latencies, faults, final command) at the end (its directory must exist; checked before the run starts)' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand run" -l sim-fault -d 'Simulated backend only, for testing the safety supervisor: make a simulated device misbehave from a given cycle. KIND:AXIS@FROM[-TO] with KIND one of dropout, nan, stuck, over-range (AXIS radial or tangential), or read-error@FROM[-TO]; the fault shows in cycles FROM..TO (TO excluded; without it, for ever). Repeatable' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand run" -l depth-ramp-mm -d 'Simulated backend only: grow the depth of cut linearly from A to B mm over --duration-s (required), the spindle at `cutting.spindle_speed_rpm`: the depth-ramp experiment, where the simulated lathe starts to chatter and the detector says so (the summary\'s `chatter.episodes`; `lathe-avc lobes` gives the limit)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand run" -l lead-in-s -d 'With --depth-ramp-mm: cut A mm steadily for this long first, s, then grow the depth to B mm by the end of --duration-s (the detector arms 2.5 s after the start and learns the stable cut meanwhile)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand run" -l passive -d 'Observe only: the loop, the estimator, the supervisor and telemetry run with the command held at zero; record a cut so with `monitor --csv FILE` for `commission --passive-record FILE`'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand run" -s h -l help -d 'Print help'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand run" -s V -l version -d 'Print version'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand simulate" -s c -l config -d 'Configuration file (TOML). Without it, the embedded default (the simulated lathe, configs/sim.toml) is used' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand simulate" -l duration-s -l duration -d 'Simulated cutting time per run, s (finite and > 0). `--duration` is the old spelling' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand simulate" -l seed -d 'Seed of the disturbance realization (default: the config\'s `sim.seed`)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand simulate" -l out -d 'Directory for traces, summary.json and figures (created when missing; checked before the simulation starts)' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand simulate" -l truth -d 'Build the simulated lathe from this configuration instead of `--config` (the controller is still designed from `--config`; the loop rates must agree): e.g. the nominal design run on a machine described by its commissioned configuration' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand simulate" -l spindle-speed-rpm -d 'Cut at this spindle speed, rev/min (default: `cutting.spindle_speed_rpm`)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand simulate" -l depth-of-cut-mm -d 'Cut this deep, mm (default: `cutting.depth_of_cut_mm`, the depth the force model was identified at; the cutting force scales with the depth)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand simulate" -l depth-ramp-mm -d 'Grow the depth linearly from A to B mm over the run (the truth only; not with `--depth-of-cut-mm`): the summary\'s verdicts then say at which depth the truth started to chatter (`onset_depth_mm`) and the detector\'s at which it saw it' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand simulate" -l lead-in-s -d 'With --depth-ramp-mm: cut A mm steadily for this long first, s, then grow the depth to B mm by the end of --duration-s' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand simulate" -l overlap -d 'The overlap factor mu, 0..1 (default: `cutting.overlap_factor`; 0 turns the regeneration off)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand simulate" -l json -d 'Print summary.json to stdout instead of the text report'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand simulate" -s h -l help -d 'Print help'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand simulate" -s V -l version -d 'Print version'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand identify" -l data -d 'Force-displacement record: CSV with the header `time_s,displacement_m,force_N`, uniformly sampled (time in s; tool displacement in m, positive into the workpiece; cutting force in N, pushing the tool out of the cut), as `experiment` writes it' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand identify" -l model -d 'Model to linearize and write: `arx` (eq. 19, least squares), `narx` (sigmoid network, eqs. 21-22, Levenberg-Marquardt; the paper\'s choice), `hw` (Hammerstein-Wiener, polynomial nonlinearities) or `ss` (state space by subspace identification, MOESP)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand identify" -l na -d 'Past forces in the regressor (tau of eq. 19), samples' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand identify" -l nb -d 'Consecutive displacement terms x(t - nk) .. x(t - nk - nb + 1) (mu of eq. 19), samples' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand identify" -l nk -d 'Input delay: the first displacement lag, samples (0: x(t) enters, as in eq. 19)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand identify" -l input-lags -d 'Extra displacement lags, samples: a comma list of lags and inclusive ranges (`271..274` = 271,272,273,274), e.g. around the spindle period for a regenerative record (`experiment --overlap` > 0; `experiment` prints the lags). The linearized model has as many states as the largest lag, so with --out the largest lag must stay at or below the controller\'s limit of 9 states. Default: none' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand identify" -l units -d 'NARX sigmoid units (n of eq. 22\'s g)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand identify" -l degree -d 'Hammerstein-Wiener polynomial degree of the input and output nonlinearities' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand identify" -l states -d 'State-space model order for `--model ss`, states (at most 9 with --out)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand identify" -l validation-fraction -d 'Fraction of the record, at its end, held out for validation (dimensionless, in (0, 1)); the fits are computed on it' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand identify" -l max-iterations -d 'Levenberg-Marquardt iterations (NARX, Hammerstein-Wiener, PEM)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand identify" -l seed -d 'Seed of the NARX network\'s initialization' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand identify" -l out -d 'Write the chosen model, linearized at its operating point in the eq. 28 form, as a force-model file: the keys of `[axes.<name>.force_model]`, for `force_model_file = ..` in a configuration. Refused (nothing written) when the model has more states than the controller supports (9) or is not stable. Every output path is checked before fitting' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand identify" -l compare-csv -d 'Write the comparison traces (time s, measured and simulated force N per model) as CSV (default with --out: `<out stem>-compare.csv`)' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand identify" -l plot -d 'Write the comparison plot (figure 3) as STEM.png and STEM.svg (default with --out: `<out stem>-compare`)' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand identify" -l pem -d 'Refine the state-space model by output-error prediction-error minimization (PEM, the paper\'s LinMod3)'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand identify" -l no-compare -d 'Fit only the chosen model (by default all four are fitted with the same orders, for the comparison)'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand identify" -l json -d 'Print JSON (coefficients in eq. 19 signs, fits %, operating point, linearized model) instead of text'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand identify" -l quiet -d 'No progress bar, and the per-model log lines at debug level only'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand identify" -s h -l help -d 'Print help'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand identify" -s V -l version -d 'Print version'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand experiment" -l out -d 'Where to write the record: CSV with the header `time_s,displacement_m,force_N` (displacement positive into the workpiece, force pushing the tool out of the cut). Its directory must exist (checked before the experiment runs)' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand experiment" -l duration-s -l duration -d 'Length of the record, s (finite and > 0)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand experiment" -l sample-rate-hz -d 'Sampling rate of the record, Hz (use the controller\'s loop rate, so that the identified model needs no resampling)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand experiment" -l seed -d 'Seed of the excitation phases (or noise) and of the measurement noise' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand experiment" -l noise -d 'Measurement noise: standard deviation as a fraction of each signal\'s standard deviation (dimensionless; 0.01 = 1 %)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand experiment" -l excitation -d 'Displacement excitation: `multisine` (random-phase harmonics of 5 Hz in the band) or `noise` (band-limited white noise)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand experiment" -l amplitude-m -d 'RMS of the actuator\'s displacement excitation, m' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand experiment" -l band-low-hz -d 'Lower edge of the excitation band, Hz' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand experiment" -l band-high-hz -d 'Upper edge of the excitation band, Hz (below Nyquist)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand experiment" -l spindle-rpm -d 'Spindle speed, rev/min (sets the spindle period T of the regenerative term)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand experiment" -l depth-mm -d 'Depth of cut = width of cut b, mm' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand experiment" -l feed-mm -d 'Feed per revolution = nominal chip thickness h0, mm' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand experiment" -l kc11-n-per-mm2 -d 'Kienzle specific cutting force k_c1.1 at h = b = 1 mm, N/mm^2. The default is the main (tangential) cutting force\'s for Al 6061; for a radial-axis model use the thrust force\'s, about 0.3-0.5 of it' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand experiment" -l mc -d 'Kienzle exponent m_c (dimensionless, in [0, 1)): F = k_c1.1 b h^(1 - m_c)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand experiment" -l overlap -d 'Regenerative overlap factor mu (dimensionless, in [0, 1]) of the chip thickness h = h0 + x(t) - mu x(t - T), T the spindle period. 0 (default): no regeneration, the force law the paper identifies at orders 4/4; its model goes straight into `design`. 1: a full-overlap plunge or face cut; identifying it needs `identify --input-lags` at the spindle period (printed), and the resulting model has ~T x sample rate states, more than the controller takes (`identify --out` refuses it)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand experiment" -l mass-kg -d 'Moving mass of the tool-actuator assembly, kg' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand experiment" -l stiffness-n-per-m -d 'Actuator stiffness k, N/m' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand experiment" -l damping-kg-per-s -d 'Actuator damping b, kg/s (= N s/m)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand experiment" -l oversample -d 'Integration (RK4) steps per output sample' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand experiment" -l warmup-s -d 'Simulated time discarded before the record (transients), s' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand experiment" -l force-feedback -d 'Feed the cutting force back into the tool dynamics (with --overlap > 0 and the default damping this chatters)'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand experiment" -s h -l help -d 'Print help'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand experiment" -s V -l version -d 'Print version'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand monitor" -l service -d 'iceoryx2 service name (default: `telemetry.service_name` of --config, else "lathe-avc/telemetry")' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand monitor" -s c -l config -d 'Take the service name (`telemetry.service_name`) from this configuration file (without it and without --service: "lathe-avc/telemetry", the default the daemon uses)' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand monitor" -l csv -d 'Record every sample to FILE (CSV, one row per sample, units in the header). Its directory must exist' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand monitor" -l count -d 'Stop after N samples' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand monitor" -l timeout-s -d 'Stop after S seconds, in every mode (an error if `--count` was not reached by then)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand monitor" -l json -d 'Print one JSON object per sample on stdout'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand monitor" -s h -l help -d 'Print help'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand monitor" -s V -l version -d 'Print version'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand gateway" -s c -l config -d 'Configuration file (TOML). Without it, the embedded default (the simulated lathe, configs/sim.toml) is used' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand gateway" -l endpoint -d 'Where to listen, opc.tcp://HOST:PORT (default: `gateway.endpoint`, opc.tcp://0.0.0.0:4840)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand gateway" -l state-dir -d 'Where the passive baseline is kept (default: `gateway.state_dir`, /var/lib/lathe-avc/gateway)' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand gateway" -l pki-dir -d 'The OPC UA PKI directory (default: `gateway.pki_dir`, /var/lib/lathe-avc/gateway/pki)' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand gateway" -l users-file -d 'The operators\' file (default: `gateway.users_file`; none: nobody may call the methods)' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand gateway" -l lobes-report -d 'A commissioned machine\'s `commission` report.json: the recommended spindle speed from the lobes of its measured compliances, as `lobes --frf` draws them (default: `gateway.lobes_report`; none: the design model\'s lobes)' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand gateway" -s h -l help -d 'Print help'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand gateway" -s V -l version -d 'Print version'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand gateway-user; and not __fish_seen_subcommand_from add" -s h -l help -d 'Print help'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand gateway-user; and not __fish_seen_subcommand_from add" -s V -l version -d 'Print version'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand gateway-user; and not __fish_seen_subcommand_from add" -f -a "add" -d 'Add a user (or replace the user of that name): reads the password as one line from stdin and stores its salted PBKDF2-HMAC-SHA256 hash (the file is created with mode 0600)'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand gateway-user; and __fish_seen_subcommand_from add" -l role -d '`operator` (may call ResetFault, RequestStop and SetSpindleSpeed) or `viewer` (reads only)' -r
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand gateway-user; and __fish_seen_subcommand_from add" -l users-file -d 'The users file (default: `gateway.users_file` of --config)' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand gateway-user; and __fish_seen_subcommand_from add" -s c -l config -d 'Configuration file (TOML). Without it, the embedded default (the simulated lathe, configs/sim.toml) is used' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand gateway-user; and __fish_seen_subcommand_from add" -s h -l help -d 'Print help'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand gateway-user; and __fish_seen_subcommand_from add" -s V -l version -d 'Print version'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand generate-docs" -l out -d 'Directory to write into (created when missing); files there are overwritten' -r -F
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand generate-docs" -s h -l help -d 'Print help'
complete -c lathe-avc -n "__fish_lathe_avc_using_subcommand generate-docs" -s V -l version -d 'Print version'

//! The command line: one binary, `lathe-avc`, with a subcommand per job. Each subcommand's work
//! lives in [`crate::commands`]; this module only parses arguments and dispatches.

use crate::cli_args::ConfigArg;
use crate::commands;
use crate::config;
use clap::{Parser, Subcommand};
use std::path::PathBuf;

/// Active vibration control of a lathe's cutting tool (El-Sinawi P-LQG).
#[derive(Debug, Parser)]
#[command(name = "lathe-avc", version, about, long_about = None, propagate_version = true)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Emulate the CAN probe and amplifier nodes over the simulated lathe (lockstep on SYNC),
    /// with fault modes, for testing the daemon's SocketCAN backend.
    CanDevice(Box<commands::can_device::CanDeviceArgs>),
    /// Check a CAN device (probe and amplifier nodes) against the protocol's "What a device
    /// must do": plays the daemon's side and prints a pass/fail table; exits 1 on a failed MUST.
    CanConformance(commands::can_conformance::CanConformanceArgs),
    /// Check a configuration as `run` would before starting (the design and its mismatch
    /// screen included) and print what it describes.
    Check(ConfigArg),
    /// Commission the machine: excite the tool through the HAL (the supervisor armed), fit
    /// m, k, b and the actuation delay per axis, measure the probe's noise floor and, from a
    /// passive record, the disturbance modes; write plant.toml (to include), report.json and
    /// figures. On SocketCAN only with --spindle-stopped.
    Commission(commands::commission::CommissionArgs),
    /// Print a complete, commented configuration template: every key with its unit, default
    /// and meaning, as TOML that loads (the embedded default's values).
    ConfigTemplate,
    /// Design the P-LQG controller: augmented model, K_R, M, poles, margins, the mismatch
    /// screen and the predicted reduction per axis. Exits non-zero when a screen point is
    /// unstable (unless --allow-fragile).
    Design {
        /// The configuration file (`--config`; the embedded default without it).
        #[command(flatten)]
        config: ConfigArg,
        /// Print JSON instead of text: the law exactly as the daemon runs it.
        #[arg(long)]
        json: bool,
        /// Report a design that is unstable somewhere on the mismatch screen without failing
        /// (for studies; `run` refuses such a design).
        #[arg(long)]
        allow_fragile: bool,
        /// Draw per axis the loop's Bode plot with |S| and |T|, and its Nyquist plot, with the
        /// margins marked, into DIR (created when missing): `loop-<axis>` and `nyquist-<axis>`,
        /// PNG and SVG.
        #[arg(long, value_name = "DIR", value_parser = crate::cli_args::output_dir)]
        plot: Option<PathBuf>,
    },
    /// Plan the loop rate of the CAN bus: for both cycle modes (sync, probe) the rates the bus
    /// carries within can.max_bus_load_fraction, with the bus load, the sample-to-actuation
    /// delay, the predicted reduction per axis and the mismatch screen's worst case; names the
    /// best.
    Plan {
        /// The configuration file (`--config`; the embedded default without it).
        #[command(flatten)]
        config: ConfigArg,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
        /// Step between candidate rates, Hz (each mode's highest rate is a candidate too).
        #[arg(long, value_name = "HZ", default_value_t = crate::plan::DEFAULT_STEP_HZ)]
        step_hz: f64,
    },
    /// Fill a disturbance-model section from a recorded passive probe signal (a simulate
    /// trace or a monitor CSV): the narrow-band modes of its spectrum, fitted as resonator
    /// forces, and the hardness and bias states from the configuration.
    DisturbanceFit(commands::disturbance_fit::DisturbanceFitArgs),
    /// Solve one discrete algebraic Riccati equation given as JSON (A, B, Q, R, optional S, each
    /// a list of rows): prints X, K, the closed-loop eigenvalues and the residual.
    Dare {
        /// The problem, in the format of the cases in dare_cases.json.
        #[arg(long, value_name = "FILE.json")]
        input: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// The stability lobes per axis: the chatter-free depth of cut over spindle speed for the
    /// passive tool and with the P-LQG loop closed, and the configured cut's margin; figures,
    /// JSON and the compliances as FRF files.
    Lobes(commands::lobes::LobesArgs),
    /// The sample mean variance of section 2 (eq. 17) for a set of cutting conditions, and the
    /// cutting-force scatter it causes.
    Microhardness(commands::microhardness::MicrohardnessArgs),
    /// Run the controller daemon (the simulated lathe by default).
    Run(commands::run::RunArgs),
    /// Run the study of section 6 on the simulated lathe: passive vs controlled tool.
    Simulate(commands::simulate::SimulateArgs),
    /// Identify the cutting-force model from a force-displacement record (section 3: ARX,
    /// NARX, Hammerstein-Wiener, state space), compare the fits (figure 3) and write the
    /// linearized model (eq. 28) for `force_model_file`.
    Identify(commands::identify::IdentifyArgs),
    /// Write a virtual orthogonal-cutting record with a known truth (Kienzle force law,
    /// tool-actuator dynamics, optional regeneration), to try `identify` without a lathe.
    Experiment(commands::experiment::ExperimentArgs),
    /// Watch the daemon's live telemetry: a scope on a terminal, or JSON/CSV/status lines.
    Monitor(commands::monitor::MonitorArgs),
    /// The OPC UA gateway for the shop floor: subscribes to the daemon's telemetry and serves
    /// the machine's state, windowed vibration figures, chatter episodes, loop health,
    /// configuration and a recommended spindle speed, with the operator methods ResetFault,
    /// RequestStop and SetSpindleSpeed (a separate process, never on the real-time path;
    /// docs/src/opcua.md).
    Gateway(commands::gateway::GatewayArgs),
    /// Manage the gateway's operators' file (salted password hashes): `gateway-user add NAME`.
    GatewayUser(commands::gateway::GatewayUserArgs),
    /// Write the manual pages (DIR/man: lathe-avc.1 and one page per subcommand), the bash,
    /// zsh and fish completions (DIR/completions) and the user guide's command and
    /// configuration-key references (DIR/src/reference), from this command line's definition
    /// and the configuration schema. The repository keeps them in docs/ (`generate-docs --out
    /// docs`); the Debian package installs the pages and completions.
    GenerateDocs {
        /// Directory to write into (created when missing); files there are overwritten.
        #[arg(long, value_name = "DIR", value_parser = crate::cli_args::output_dir)]
        out: PathBuf,
    },
}

/// Runs a parsed command line; the text to print goes to stdout. Returns the exit code.
pub fn run(cli: Cli) -> Result<u8, Box<dyn std::error::Error>> {
    match cli.command {
        Command::Run(args) => return commands::run::run(&args),
        Command::CanDevice(args) => return commands::can_device::run(&args),
        Command::CanConformance(args) => return commands::can_conformance::run(&args),
        Command::Commission(args) => return commands::commission::run(&args),
        Command::ConfigTemplate => print!("{}", config::template::template()?),
        Command::Check(c) => {
            let loaded = c.load()?;
            print!("{}", commands::check::run(&loaded)?);
        }
        Command::Design {
            config,
            json,
            allow_fragile,
            plot,
        } => {
            let loaded = config.load()?;
            println!(
                "{}",
                commands::design::run(&loaded, json, allow_fragile, plot.as_deref())?
            );
        }
        Command::Plan {
            config,
            json,
            step_hz,
        } => {
            let loaded = config.load()?;
            print!("{}", commands::plan::run(&loaded, json, step_hz)?);
        }
        Command::Simulate(args) => commands::simulate::run(&args)?,
        Command::Lobes(args) => commands::lobes::run(&args)?,
        Command::DisturbanceFit(args) => {
            print!("{}", commands::disturbance_fit::run(&args)?)
        }
        Command::Dare { input, json } => println!("{}", commands::dare::run(&input, json)?),
        Command::Microhardness(args) => {
            println!("{}", commands::microhardness::run(&args)?)
        }
        Command::Identify(args) => {
            println!("{}", commands::identify::run(&args)?.trim_end())
        }
        Command::Experiment(args) => {
            println!("{}", commands::experiment::run(&args)?.trim_end())
        }
        Command::Monitor(args) => commands::monitor::run(&args)?,
        Command::Gateway(args) => commands::gateway::run(&args)?,
        Command::GatewayUser(args) => println!("{}", commands::gateway::run_user(&args)?),
        Command::GenerateDocs { out } => {
            print!(
                "{}",
                commands::generate_docs::run(<Cli as clap::CommandFactory>::command(), &out)?
            )
        }
    }
    Ok(0)
}

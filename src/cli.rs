//! The command line: one binary, `lathe-avc`, with a subcommand per job. Each subcommand's work
//! lives in [`crate::commands`]; this module only parses arguments and dispatches.

pub use crate::cli_args::ConfigArg;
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
    CanDevice(commands::can_device::CanDeviceArgs),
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
        /// margins marked, into DIR (created when missing): loop-<axis> and nyquist-<axis>,
        /// PNG and SVG.
        #[arg(long, value_name = "DIR", value_parser = crate::cli_args::output_dir)]
        plot: Option<PathBuf>,
    },
    /// Plan the loop rate of the CAN bus: for both cycle modes (sync, probe) the rates the bus
    /// carries within can.max_bus_load_fraction, with the bus load, the sample-to-actuation
    /// delay, the predicted reduction per axis and the mismatch screen's worst case; names the
    /// best.
    Plan {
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
    /// The sample mean variance of section 2 (eq. 17) for a set of cutting conditions, and the
    /// cutting-force scatter it causes.
    Microhardness(MicrohardnessCli),
    /// Run the controller daemon (the simulated lathe by default).
    Run(commands::run::RunArgs),
    /// Run the study of section 6 on the simulated lathe: passive vs controlled tool.
    Simulate(commands::simulate::SimulateArgs),
    /// Identify the cutting-force model from a force-displacement record (section 3: ARX,
    /// NARX, Hammerstein-Wiener, state space), compare the fits (figure 3) and write the
    /// linearized model (eq. 28) for `force_model_file`.
    Identify(commands::identify::IdentifyCli),
    /// Write a virtual orthogonal-cutting record with a known truth (Kienzle force law,
    /// tool-actuator dynamics, optional regeneration), to try `identify` without a lathe.
    Experiment(commands::experiment::ExperimentCli),
    /// Watch the daemon's live telemetry: a scope on a terminal, or JSON/CSV/status lines.
    Monitor(commands::monitor::MonitorArgs),
}

/// `microhardness` arguments (workshop units). The cutting conditions and the hardness
/// statistics come from the `[cutting]` and `[microhardness]` tables of `--config` (default: the
/// embedded configs/sim.toml); each flag overrides its key.
#[derive(Debug, Clone, clap::Args)]
pub struct MicrohardnessCli {
    #[command(flatten)]
    pub config: ConfigArg,
    /// Workpiece diameter D, mm (default: cutting.workpiece_diameter_mm).
    #[arg(long, value_name = "MM")]
    pub diameter_mm: Option<f64>,
    /// Feed f, mm per revolution (default: cutting.feed_mm_per_rev).
    #[arg(long, value_name = "MM")]
    pub feed_mm: Option<f64>,
    /// Depth of cut d, mm (default: cutting.depth_of_cut_mm).
    #[arg(long, value_name = "MM")]
    pub depth_mm: Option<f64>,
    /// Samples per revolution n_s (default: microhardness.samples_per_rev).
    #[arg(long, value_name = "N")]
    pub samples_per_rev: Option<u32>,
    /// Correlation coefficient function rho(r): exponential or gaussian (default:
    /// microhardness.correlation).
    #[arg(long)]
    pub correlation: Option<crate::microhardness::Correlation>,
    /// Correlation length L, µm (default: microhardness.correlation_length_um).
    #[arg(long, value_name = "UM")]
    pub correlation_length_um: Option<f64>,
    /// Population standard deviation sigma_a, HV (gives sigma_s in HV; default:
    /// microhardness.sigma_hv).
    #[arg(long, value_name = "HV")]
    pub sigma_hv: Option<f64>,
    /// Population mean mu_a, HV (with sigma_a: the relative force variation; default:
    /// microhardness.mean_hv).
    #[arg(long, value_name = "HV")]
    pub mean_hv: Option<f64>,
    /// Static cutting force, N (gives the force standard deviation in N; no default: the
    /// configuration has one per axis).
    #[arg(long = "static-force-n", value_name = "N")]
    pub static_force_n: Option<f64>,
    /// Spindle speed, rev/min (gives the time one sample is under the tool; default:
    /// cutting.spindle_speed_rpm).
    #[arg(long, value_name = "RPM")]
    pub spindle_rpm: Option<f64>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

impl MicrohardnessCli {
    /// The command's arguments: the configuration's values, overridden by the flags given.
    pub fn resolve(
        &self,
    ) -> Result<commands::microhardness::MicrohardnessArgs, config::ConfigError> {
        let loaded = self.config.load()?;
        let (c, m) = (&loaded.config.cutting, &loaded.config.microhardness);
        let correlation = match m.correlation {
            config::CorrelationKind::Exponential => crate::microhardness::Correlation::Exponential,
            config::CorrelationKind::Gaussian => crate::microhardness::Correlation::Gaussian,
        };
        Ok(commands::microhardness::MicrohardnessArgs {
            diameter_mm: self.diameter_mm.unwrap_or(c.workpiece_diameter_mm),
            feed_mm: self.feed_mm.unwrap_or(c.feed_mm_per_rev),
            depth_mm: self.depth_mm.unwrap_or(c.depth_of_cut_mm),
            samples_per_rev: self.samples_per_rev.unwrap_or(m.samples_per_rev),
            correlation: self.correlation.unwrap_or(correlation),
            correlation_length_um: self
                .correlation_length_um
                .unwrap_or(m.correlation_length_um),
            sigma_hv: Some(self.sigma_hv.unwrap_or(m.sigma_hv)),
            mean_hv: Some(self.mean_hv.unwrap_or(m.mean_hv)),
            static_force_n: self.static_force_n,
            spindle_rpm: Some(self.spindle_rpm.unwrap_or(c.spindle_speed_rpm)),
            json: self.json,
        })
    }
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
        Command::DisturbanceFit(args) => {
            print!("{}", commands::disturbance_fit::run(&args)?)
        }
        Command::Dare { input, json } => println!("{}", commands::dare::run(&input, json)?),
        Command::Microhardness(args) => {
            println!("{}", commands::microhardness::run(&args.resolve()?)?)
        }
        Command::Identify(args) => {
            println!("{}", commands::identify::run_cli(&args)?.trim_end())
        }
        Command::Experiment(args) => {
            println!("{}", commands::experiment::run_cli(&args)?.trim_end())
        }
        Command::Monitor(args) => commands::monitor::run(&args)?,
    }
    Ok(0)
}

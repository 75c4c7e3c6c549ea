//! The command line: one binary, `lathe-avc`, with a subcommand per job. Each subcommand's work
//! lives in [`crate::commands`]; this module only parses arguments and dispatches.

use crate::commands;
use crate::config::{self, LoadedConfig};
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
    /// Check a configuration file and print what it describes.
    Check(ConfigArg),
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

/// `--config FILE` (default: the embedded `configs/sim.toml`).
#[derive(Debug, Clone, clap::Args)]
pub struct ConfigArg {
    /// Configuration file (TOML). Without it, the embedded default (the simulated lathe,
    /// configs/sim.toml) is used.
    #[arg(long, short = 'c', value_name = "FILE")]
    pub config: Option<PathBuf>,
}

impl ConfigArg {
    /// Loads and validates the configuration.
    pub fn load(&self) -> Result<LoadedConfig, config::ConfigError> {
        match &self.config {
            Some(path) => config::load_file(path),
            None => config::embedded_default(),
        }
    }
}

/// `microhardness` arguments (workshop units).
#[derive(Debug, Clone, clap::Args)]
pub struct MicrohardnessCli {
    /// Workpiece diameter D, mm.
    #[arg(long)]
    pub diameter_mm: f64,
    /// Feed f, mm per revolution.
    #[arg(long)]
    pub feed_mm: f64,
    /// Depth of cut d, mm.
    #[arg(long)]
    pub depth_mm: f64,
    /// Samples per revolution n_s.
    #[arg(long)]
    pub samples_per_rev: u32,
    /// Correlation coefficient function rho(r): exponential or gaussian.
    #[arg(long)]
    pub correlation: crate::microhardness::Correlation,
    /// Correlation length L, um.
    #[arg(long)]
    pub correlation_length_um: f64,
    /// Population standard deviation sigma_a, HV (gives sigma_s in HV).
    #[arg(long)]
    pub sigma_hv: Option<f64>,
    /// Population mean mu_a, HV (with --sigma-hv: the relative force variation).
    #[arg(long)]
    pub mean_hv: Option<f64>,
    /// Static cutting force, N (with the two above: the force standard deviation in N).
    #[arg(long = "static-force-n")]
    pub static_force_n: Option<f64>,
    /// Spindle speed, rev/min (gives the time one sample is under the tool).
    #[arg(long)]
    pub spindle_rpm: Option<f64>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

impl From<&MicrohardnessCli> for commands::microhardness::MicrohardnessArgs {
    fn from(c: &MicrohardnessCli) -> Self {
        Self {
            diameter_mm: c.diameter_mm,
            feed_mm: c.feed_mm,
            depth_mm: c.depth_mm,
            samples_per_rev: c.samples_per_rev,
            correlation: c.correlation,
            correlation_length_um: c.correlation_length_um,
            sigma_hv: c.sigma_hv,
            mean_hv: c.mean_hv,
            static_force_n: c.static_force_n,
            spindle_rpm: c.spindle_rpm,
            json: c.json,
        }
    }
}

/// Runs a parsed command line; the text to print goes to stdout. Returns the exit code.
pub fn run(cli: Cli) -> Result<u8, Box<dyn std::error::Error>> {
    match cli.command {
        Command::Run(args) => return commands::run::run(&args),
        Command::CanDevice(args) => return commands::can_device::run(&args),
        Command::Check(c) => {
            let loaded = c.load()?;
            print!("{}", commands::check::summary(&loaded));
        }
        Command::Design {
            config,
            json,
            allow_fragile,
        } => {
            let loaded = config.load()?;
            println!("{}", commands::design::run(&loaded, json, allow_fragile)?);
        }
        Command::Simulate(args) => commands::simulate::run(&args)?,
        Command::DisturbanceFit(args) => {
            print!("{}", commands::disturbance_fit::run(&args)?)
        }
        Command::Dare { input, json } => println!("{}", commands::dare::run(&input, json)?),
        Command::Microhardness(args) => {
            println!("{}", commands::microhardness::run(&(&args).into())?)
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

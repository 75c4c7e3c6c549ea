//! `lathe-avc gateway`: the OPC UA gateway (crate `lathe-gateway`), and `gateway-user add`, its
//! operators' file. Thin: the configuration, its design exactly as `design --json` reports it
//! (the margins of [`crate::commands::design::report`]), the identity, the controlled lobes of
//! the design model as a plain [`SpeedTable`] (the recommended spindle speed), the settings.

use crate::cli_args::ConfigArg;
use crate::config::LoadedConfig;
use lathe_gateway::users::{PBKDF2_ITERATIONS, Role, User, hash_password, upsert_user};
use lathe_gateway::{AxisMargins, GatewaySettings, MachineIdentity, SpeedTable};
use std::path::PathBuf;

/// Arguments of `gateway`.
#[derive(Debug, Clone, clap::Args)]
pub struct GatewayArgs {
    /// The configuration file (`--config`; the embedded default without it).
    #[command(flatten)]
    pub config: ConfigArg,
    /// Where to listen, opc.tcp://HOST:PORT (default: `gateway.endpoint`,
    /// opc.tcp://0.0.0.0:4840).
    #[arg(long, value_name = "URL")]
    pub endpoint: Option<String>,
    /// Where the passive baseline is kept (default: `gateway.state_dir`,
    /// /var/lib/lathe-avc/gateway).
    #[arg(long, value_name = "DIR")]
    pub state_dir: Option<PathBuf>,
    /// The OPC UA PKI directory (default: `gateway.pki_dir`, /var/lib/lathe-avc/gateway/pki).
    #[arg(long, value_name = "DIR")]
    pub pki_dir: Option<PathBuf>,
    /// The operators' file (default: `gateway.users_file`; none: nobody may call the methods).
    #[arg(long, value_name = "FILE")]
    pub users_file: Option<PathBuf>,
}

/// Arguments of `gateway-user`.
#[derive(Debug, Clone, clap::Args)]
pub struct GatewayUserArgs {
    /// What to do with the users file.
    #[command(subcommand)]
    pub action: GatewayUserAction,
}

/// What `gateway-user` does.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum GatewayUserAction {
    /// Add a user (or replace the user of that name): reads the password as one line from
    /// stdin and stores its salted PBKDF2-HMAC-SHA256 hash (the file is created with mode 0600).
    Add {
        /// Login name (no spaces).
        name: String,
        /// `operator` (may call ResetFault, RequestStop and SetSpindleSpeed) or `viewer` (reads
        /// only).
        #[arg(long, default_value = "operator")]
        role: String,
        /// The users file (default: `gateway.users_file` of --config).
        #[arg(long, value_name = "FILE")]
        users_file: Option<PathBuf>,
        /// The configuration file (`--config`; the embedded default without it).
        #[command(flatten)]
        config: ConfigArg,
    },
}

/// The configuration's identity: file, SHA-256 of the configuration as loaded (every file,
/// [`crate::config::ConfigIdentity`]), loop rate, delay and the design's margins per axis (as
/// `design --json`), and the speed table of the same design: per speed of the lobes' default grid
/// (`lobes`' 300-8000 rev/min) the lower of the two axes' controlled depth limits (design
/// model), against `cutting.depth_of_cut_mm`.
pub fn identity_and_speeds(
    loaded: &LoadedConfig,
) -> Result<(MachineIdentity, SpeedTable), crate::config_design::DesignError> {
    let assessed = crate::commands::design::assess(loaded)?;
    let speeds = speed_table(&assessed.lobes, loaded.config.cutting.depth_of_cut_mm);
    let report = crate::commands::design::report(loaded, &assessed);
    let margins = |i: usize| {
        let m = report.axes.get(i).map(|a| a.margins);
        AxisMargins {
            gain_margin_db: m.and_then(|m| m.gain_margin_db).unwrap_or(f64::NAN),
            phase_margin_deg: m.and_then(|m| m.phase_margin_deg).unwrap_or(f64::NAN),
            delay_margin_s: m.and_then(|m| m.delay_margin_s).unwrap_or(f64::NAN),
        }
    };
    let identity = MachineIdentity {
        config_file: loaded.source_name.clone(),
        config_sha256: loaded.identity.sha256.clone(),
        loop_rate_hz: report.loop_rate_hz,
        actuation_delay_s: report.actuation_delay_s,
        margins: [margins(0), margins(1)],
    };
    Ok((identity, speeds))
}

/// The controlled limits of every axis on their common speed grid, the lower one per speed.
pub fn speed_table(lobes: &[crate::chatter::AxisLobes], depth_of_cut_mm: f64) -> SpeedTable {
    let speeds = lobes
        .first()
        .map_or(&[][..], |a| &a.controlled.spindle_speed_rpm[..]);
    let limits: Vec<&[f64]> = lobes
        .iter()
        .map(|a| &a.controlled.depth_limit_mm[..])
        .collect();
    SpeedTable::from_axes(speeds, &limits, depth_of_cut_mm)
}

/// Runs the gateway until SIGINT/SIGTERM.
pub fn run(args: &GatewayArgs) -> Result<(), Box<dyn std::error::Error>> {
    let loaded = args.config.load()?;
    let (identity, speeds) = identity_and_speeds(&loaded)?;
    let c = &loaded.config;
    let g = &c.gateway;
    let settings = GatewaySettings {
        service_name: c.telemetry.service_name.clone(),
        endpoint_url: args.endpoint.clone().unwrap_or_else(|| g.endpoint.clone()),
        pki_dir: args.pki_dir.clone().unwrap_or_else(|| g.pki_dir.clone()),
        state_dir: args
            .state_dir
            .clone()
            .unwrap_or_else(|| g.state_dir.clone()),
        users_file: args.users_file.clone().or_else(|| g.users_file.clone()),
        allow_insecure_none: g.allow_insecure_none,
        trust_all_client_certificates: g.trust_all_client_certificates,
        offline_timeout_s: g.offline_timeout_s,
    };
    lathe_gateway::run(settings, identity, speeds)?;
    Ok(())
}

/// `gateway-user add`: the line it prints.
pub fn run_user(args: &GatewayUserArgs) -> Result<String, Box<dyn std::error::Error>> {
    let GatewayUserAction::Add {
        name,
        role,
        users_file,
        config,
    } = &args.action;
    let role =
        Role::parse(role).ok_or_else(|| format!("--role {role:?}: expected operator or viewer"))?;
    let path =
        match users_file {
            Some(p) => p.clone(),
            None => config.load()?.config.gateway.users_file.ok_or(
                "no users file: give --users-file FILE or set gateway.users_file in --config",
            )?,
        };
    let mut password = String::new();
    std::io::stdin()
        .read_line(&mut password)
        .map_err(|e| format!("reading the password from stdin: {e}"))?;
    let password = password.trim_end_matches(['\n', '\r']);
    if password.is_empty() {
        return Err("empty password (give it as one line on stdin)".into());
    }
    let user = User {
        name: name.clone(),
        role,
        hash: hash_password(password, PBKDF2_ITERATIONS),
    };
    upsert_user(&path, &user)?;
    Ok(format!(
        "{} {} written to {}",
        role.name(),
        name,
        path.display()
    ))
}

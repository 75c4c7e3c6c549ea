//! `lathe-avc can-conformance`: runs the conformance kit ([`lathe_hal::can::conformance`]) against the
//! device on a SocketCAN interface and prints its report; the exit code is 1 when any MUST
//! fails.

use crate::cli_args::ConfigArg;
use lathe_hal::can::conformance::{
    ConformanceReport, Machine, check_device, passes, receive_ids, table,
};
use lathe_hal::can::{Codec, SocketIo, SocketSetup};

/// Arguments of `can-conformance`.
#[derive(Debug, Clone, clap::Args)]
pub struct CanConformanceArgs {
    /// SocketCAN interface the device is on (replaces the config's can.interface).
    #[arg(long, value_name = "IFACE")]
    pub iface: String,
    /// The configuration file (`--config`; the embedded default without it).
    #[command(flatten)]
    pub config: ConfigArg,
    /// Print the results as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// What the kit needs of the configured machine: the loop rate, the force limits and the
/// tools' stiffness.
pub fn machine(config: &crate::config::Config) -> Machine {
    let axes = [&config.axes.radial, &config.axes.tangential];
    Machine {
        loop_rate_hz: config.controller.loop_rate_hz,
        force_limit_n: axes.map(|a| a.actuator.force_limit_n),
        stiffness_n_per_m: axes.map(|a| a.tool.stiffness_n_per_m),
    }
}

/// Runs the kit; returns the exit code (0 all MUST pass, 1 a MUST failed).
pub fn run(args: &CanConformanceArgs) -> Result<u8, Box<dyn std::error::Error>> {
    let loaded = args.config.load()?;
    let config = &loaded.config;
    let mut can = config.can_config();
    can.interface = args.iface.clone();
    let codec = Codec::new(&can).map_err(|e| format!("CAN config: {e}"))?;
    let receive = receive_ids(&codec);
    let io = SocketIo::open(&SocketSetup {
        interface: &can.interface,
        fd: can.fd,
        receive_ids: Some(&receive),
        error_mask: 0,
        time_dilation: can.time_dilation,
    })?;
    let checks = check_device(io, &machine(config), &can)?;
    let pass = passes(&checks);
    let report = ConformanceReport {
        interface: can.interface.clone(),
        config: loaded.source_name.clone(),
        checks,
        pass,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", table(&report));
    }
    Ok(if pass { 0 } else { 1 })
}

//! `lathe-avc can-device`: the CAN device emulator. It plays the probe node and the amplifier
//! node of the configuration's `[can]` table on a SocketCAN interface, over the simulated
//! lathe plant of the same configuration, advancing the plant one tick per SYNC (lockstep;
//! see `lathe_hal::can::device`). Fault options make the nodes misbehave after a number of
//! SYNCs, for the daemon's fault tests.

use crate::cli_args::ConfigArg;
use crate::cli_args::{output_file, positive_seconds};
use crate::plant::{Cut, Spindle, sim_plant_spec_for, sim_plant_spec_ramped};
use lathe_hal::AXES;
use lathe_hal::can::{
    CanIo, DeviceAction, DeviceEmulator, DeviceFaults, DeviceReport, MessageKind, Received,
    SendError, SocketIo, SocketSetup,
};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::Child;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Longest sleep between checks of the stop flag, ns.
const STOP_POLL_NS: u64 = 50_000_000;

/// Arguments of `can-device`.
#[derive(Debug, Clone, clap::Args)]
pub struct CanDeviceArgs {
    /// SocketCAN interface to play the nodes on (replaces the config's can.interface).
    #[arg(long, value_name = "IFACE")]
    pub iface: String,
    /// The configuration file (`--config`; the embedded default without it).
    #[command(flatten)]
    pub config: ConfigArg,
    /// Run the emulator under SCHED_FIFO at this priority (1-99). It stands for the nodes' own
    /// hardware, which the daemon's real-time thread never delays: where both share a machine
    /// (the CAN VM test), give it a priority above the daemon's `realtime.priority`. When the
    /// system refuses, it says so and runs as it is.
    #[arg(long, value_name = "PRIORITY", value_parser = clap::value_parser!(i32).range(1..=99))]
    pub realtime_priority: Option<i32>,
    /// Seed of the simulated plant (default: the config's sim.seed).
    #[arg(long, value_name = "N")]
    pub seed: Option<u64>,
    /// After answering N SYNCs both nodes fall silent: no TPDO, no heartbeat.
    #[arg(long, value_name = "N")]
    pub silent_after: Option<u64>,
    /// After N SYNCs the probe repeats its last TPDO counter (stale data).
    #[arg(long, value_name = "N")]
    pub stale_counter_after: Option<u64>,
    /// After N SYNCs: an error frame with the bus-off class (an EMCY if the interface refuses
    /// error frames), then silence.
    #[arg(long, value_name = "N")]
    pub bus_off_after: Option<u64>,
    /// After N SYNCs the amplifier sends an EMCY (0x2310, output over-current) and carries on.
    #[arg(long, value_name = "N")]
    pub emcy_after: Option<u64>,
    /// After N SYNCs the amplifier's heartbeat stops (its PDOs go on).
    #[arg(long, value_name = "N")]
    pub heartbeat_loss_after: Option<u64>,
    /// After answering N SYNCs, make the daemon's interface (--enobufs-iface) drop every frame
    /// it sends, so its next write fails with ENOBUFS: sets the limit of the pfifo qdisc on
    /// IFACE to 0 with `tc` (needs root and iproute2; add the pfifo beforehand, `tc qdisc add dev
    /// IFACE root pfifo limit 100`). Use a vxcan pair: the daemon on one end, this emulator on
    /// the other, whose frames still get through.
    #[arg(long, value_name = "N", requires = "enobufs_iface")]
    pub enobufs_after: Option<u64>,
    /// The daemon's interface for --enobufs-after.
    #[arg(long, value_name = "IFACE")]
    pub enobufs_iface: Option<String>,
    /// After N SYNCs the probe sets its sensor-fault bit (both readings invalid) in every TPDO.
    #[arg(long, value_name = "N")]
    pub sensor_fault_after: Option<u64>,
    /// At SYNC N a third node sends a spoofed TPDO (the right next counter, radial +20 µm) just
    /// before the probe's real answer.
    #[arg(long, value_name = "N")]
    pub spoof_tpdo_after: Option<u64>,
    /// From SYNC N on a third node sends a SYNC of its own after each SYNC answered (a second
    /// SYNC source; the emulated probe does not answer it).
    #[arg(long, value_name = "N")]
    pub foreign_sync_after: Option<u64>,
    /// At SYNC N a third node sends NMT reset node to the amplifier, which reboots (zero
    /// force, boot-up heartbeat, pre-operational).
    #[arg(long, value_name = "N")]
    pub nmt_reset_amplifier_after: Option<u64>,
    /// Probe-timed cycle (`can.cycle = "probe"`): the probe's sampling clock runs this many
    /// ppm off the loop period (positive: slower), finite, within +/- 100000.
    #[arg(long, value_name = "PPM", default_value_t = 0.0, allow_negative_numbers = true,
          value_parser = drift_ppm)]
    pub probe_drift_ppm: f64,
    /// Probe-timed cycle: after sample N the probe's clock stops (no more TPDOs; heartbeats
    /// go on): the loss of the probe clock.
    #[arg(long, value_name = "N")]
    pub probe_clock_stop_after: Option<u64>,
    /// Probe-timed cycle: sample N's TPDO goes out twice.
    #[arg(long, value_name = "N")]
    pub duplicate_tpdo_after: Option<u64>,
    /// Probe-timed cycle: the sample after N comes half a period early.
    #[arg(long, value_name = "N")]
    pub early_tpdo_after: Option<u64>,
    /// Stop by itself after this many seconds, finite and > 0 (default: until SIGINT/SIGTERM).
    /// `--duration` is the old spelling.
    #[arg(long = "duration-s", visible_alias = "duration", value_name = "SECONDS",
          value_parser = positive_seconds, allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Write a JSON summary at the end: frames, faults shown, the last command, the true
    /// displacement RMS, SYNC timing.
    #[arg(long, value_name = "FILE", value_parser = output_file)]
    pub summary: Option<PathBuf>,
    /// Write the true tool displacement of every tick as CSV (tick, radial m, tangential m).
    #[arg(long, value_name = "FILE", value_parser = output_file)]
    pub trace: Option<PathBuf>,
    /// Play the machine with the spindle stopped and the tool out of the cut (no cutting
    /// force, the machine modes at `sim.idle_vibration_factor`): what `commission
    /// --spindle-stopped` meets on the real lathe.
    #[arg(long, conflicts_with = "depth_ramp_mm")]
    pub spindle_stopped: bool,
    /// Cut a depth growing linearly from A to B mm over --ramp-s of the plant's time (its
    /// ticks, one per SYNC, not the wall clock), then B: the depth-ramp experiment of `run
    /// --depth-ramp-mm` played by the nodes, for a daemon's chatter detector over the bus.
    #[arg(long, value_name = "A:B", value_parser = crate::plant::DepthRampMm::parse,
          requires = "ramp_s")]
    pub depth_ramp_mm: Option<crate::plant::DepthRampMm>,
    /// The length of --depth-ramp-mm in the plant's time, s (finite, > 0).
    #[arg(long, value_name = "SECONDS", value_parser = positive_seconds,
          requires = "depth_ramp_mm")]
    pub ramp_s: Option<f64>,
}

impl CanDeviceArgs {
    fn faults(&self) -> DeviceFaults {
        DeviceFaults {
            silent_after: self.silent_after,
            stale_counter_after: self.stale_counter_after,
            bus_off_after: self.bus_off_after,
            emcy_after: self.emcy_after,
            heartbeat_loss_after: self.heartbeat_loss_after,
            block_transmit_after: self.enobufs_after,
            sensor_fault_after: self.sensor_fault_after,
            spoof_tpdo_after: self.spoof_tpdo_after,
            foreign_sync_after: self.foreign_sync_after,
            nmt_reset_amplifier_after: self.nmt_reset_amplifier_after,
            probe_clock_stop_after: self.probe_clock_stop_after,
            duplicate_tpdo_after: self.duplicate_tpdo_after,
            early_tpdo_after: self.early_tpdo_after,
        }
    }
}

/// A clock drift in ppm: finite, within +/- 100000.
fn drift_ppm(text: &str) -> Result<f64, String> {
    let v: f64 = text
        .parse()
        .map_err(|_| format!("{text:?} is not a number of ppm"))?;
    if v.is_finite() && v.abs() <= 100_000.0 {
        Ok(v)
    } else {
        Err(format!(
            "{v} ppm: expected a finite drift within +/- 100000 ppm"
        ))
    }
}

/// Percentiles of a timing, us.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct TimingUs {
    /// Samples.
    pub count: usize,
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
}

impl TimingUs {
    fn of(samples: &mut [f64]) -> Self {
        if samples.is_empty() {
            return Self::default();
        }
        samples.sort_by(f64::total_cmp);
        let at = |q: f64| samples[((samples.len() - 1) as f64 * q).round() as usize];
        Self {
            count: samples.len(),
            p50: at(0.5),
            p99: at(0.99),
            max: at(1.0),
        }
    }
}

/// The `--summary` document.
#[derive(Debug, Clone, Serialize)]
pub struct DeviceSummary {
    /// Interface played on.
    pub interface: String,
    /// Configuration source.
    pub config: String,
    /// Plant seed.
    pub seed: u64,
    /// Control tick rate of the plant, Hz.
    pub loop_rate_hz: f64,
    /// The faults asked for.
    pub faults_requested: DeviceFaults,
    /// The depth ramp cut (--depth-ramp-mm), mm, if any.
    pub depth_ramp_mm: Option<crate::plant::DepthRampMm>,
    /// Its length in the plant's time (--ramp-s), s.
    pub ramp_s: Option<f64>,
    /// What the nodes saw and did.
    #[serde(flatten)]
    pub report: DeviceReport,
    /// Frames that could not be sent (queue full or another error).
    pub send_errors: u64,
    /// Time between consecutive SYNCs, us (meaningless inside a software-emulated machine).
    pub sync_interval_us: TimingUs,
    /// From a SYNC's arrival to its TPDO handed to the kernel, us.
    pub answer_latency_us: TimingUs,
    /// What happened to the transmit-queue block (--enobufs-after).
    pub transmit_queue_block: Option<String>,
}

/// The emulator's running state besides the nodes.
struct Runner {
    io: SocketIo,
    emulator: DeviceEmulator,
    actions: Vec<DeviceAction>,
    sync_id: u32,
    enobufs_iface: Option<String>,
    tc: Option<Child>,
    block_outcome: Option<String>,
    send_errors: u64,
    last_sync_ns: Option<u64>,
    sync_intervals_us: Vec<f64>,
    answer_latencies_us: Vec<f64>,
}

impl Runner {
    /// Carries out what the nodes asked for; `received_ns` is when the frame that caused it
    /// arrived (for the answer latency of a SYNC).
    fn perform(&mut self, received_ns: Option<u64>) {
        let mut actions = std::mem::take(&mut self.actions);
        for action in actions.drain(..) {
            match action {
                DeviceAction::Send(frame) => {
                    let result = self.io.send(&frame);
                    self.count_send(result);
                    if let (Some(t0), true) = (received_ns, frame.id != self.sync_id) {
                        self.answer_latencies_us
                            .push((self.io.now_ns().saturating_sub(t0)) as f64 / 1e3);
                    }
                }
                DeviceAction::SendError(error) => {
                    if self.io.send_error(&error).is_err() {
                        self.emulator.error_frame_refused(&mut self.actions);
                    }
                }
                DeviceAction::BlockTransmitQueue => self.block_transmit_queue(),
            }
        }
        if self.actions.is_empty() {
            self.actions = actions;
        } else {
            // A fallback EMCY was queued while draining: send it now.
            self.perform(None);
        }
    }

    fn count_send(&mut self, result: Result<(), SendError>) {
        if result.is_err() {
            self.send_errors += 1;
        }
    }

    /// Starts `tc` to make the daemon interface's qdisc drop every frame: the limit of its
    /// pfifo is changed to 0 in place, which fails the next send with ENOBUFS. Without a pfifo
    /// there, it is replaced by one (racy: during a replace the kernel swaps in its noop qdisc,
    /// which drops a frame and reports success, so one frame may vanish without an error).
    fn block_transmit_queue(&mut self) {
        let Some(iface) = self.enobufs_iface.clone() else {
            self.block_outcome = Some("no --enobufs-iface given".into());
            return;
        };
        let script = "tc qdisc change dev \"$0\" root pfifo limit 0 2>/dev/null || tc qdisc replace dev \"$0\" root pfifo limit 0";
        let spawned = std::process::Command::new("sh")
            .args(["-c", script, &iface])
            .spawn();
        match spawned {
            Ok(child) => {
                self.tc = Some(child);
                self.block_outcome = Some(format!("tc: {iface} root pfifo limit 0: started"));
            }
            Err(e) => {
                tracing::error!("cannot run tc to block {iface}'s transmit queue: {e}");
                self.block_outcome = Some(format!("tc could not be started: {e}"));
            }
        }
    }

    /// Handles every queued frame.
    fn drain(&mut self) -> Result<(), String> {
        loop {
            match self.io.try_recv() {
                Ok(Some(Received::Frame(frame))) => {
                    let now = self.io.now_ns();
                    if frame.id == self.sync_id
                        && let Some(last) = self.last_sync_ns.replace(now)
                    {
                        self.sync_intervals_us
                            .push(now.saturating_sub(last) as f64 / 1e3);
                    }
                    self.emulator.on_frame(&frame, now, &mut self.actions);
                    self.perform((frame.id == self.sync_id).then_some(now));
                }
                Ok(Some(Received::Error(_))) => {}
                Ok(None) => return Ok(()),
                Err(errno) => {
                    return Err(format!(
                        "CAN interface {:?}: receive failed: {}",
                        self.io.interface(),
                        std::io::Error::from_raw_os_error(errno)
                    ));
                }
            }
        }
    }

    fn finish_tc(&mut self) {
        if let Some(mut child) = self.tc.take() {
            let outcome = match child.wait() {
                Ok(status) if status.success() => "done".to_string(),
                Ok(status) => format!("failed ({status})"),
                Err(e) => format!("could not be waited for: {e}"),
            };
            let started = self.block_outcome.take().unwrap_or_default();
            self.block_outcome = Some(started.replace("started", &outcome));
        }
    }
}

/// The identifiers the emulated nodes consume, the only ones its socket receives (a kernel
/// receive filter): SYNC, the RPDO and NMT. Under a flood of other frames the kernel then drops
/// those, not a SYNC from a full receive queue.
pub fn consumed_ids(codec: &lathe_hal::can::Codec) -> [u32; 3] {
    [
        codec.cob_id(MessageKind::Sync),
        codec.cob_id(MessageKind::Rpdo),
        codec.cob_id(MessageKind::Nmt),
    ]
}

/// The probe and amplifier nodes over `config`'s plant seeded with `seed`, with the faults,
/// the probe clock and the wire time `args` and `can` ask for.
fn emulator_of(
    args: &CanDeviceArgs,
    config: &crate::config::Config,
    can: &lathe_hal::can::CanConfig,
    seed: u64,
) -> Result<DeviceEmulator, Box<dyn std::error::Error>> {
    let spec = match (args.depth_ramp_mm, args.ramp_s) {
        (Some(ramp), Some(ramp_s)) => {
            sim_plant_spec_ramped(config, seed, &Cut::configured(config), &ramp, ramp_s)?
        }
        _ if args.spindle_stopped => sim_plant_spec_for(config, seed, Spindle::Stopped)?,
        _ => sim_plant_spec_for(config, seed, Spindle::Cutting)?,
    };
    let mut emulator = DeviceEmulator::new(can, spec, args.faults(), args.trace.is_some())
        .map_err(|e| format!("CAN config: {e}"))?;
    let period_ns = (1e9 / config.controller.loop_rate_hz).round() as u64;
    emulator.set_probe_clock(period_ns, args.probe_drift_ppm);
    if can.emulated_bus {
        // A virtual interface delivers at once; the bus this emulates does not.
        let budget = lathe_hal::can::bus_load::cycle_budget(can);
        emulator.add_wire_time(budget.tpdo_s() + budget.rpdo_s());
    }
    Ok(emulator)
}

/// Runs the emulator until SIGINT/SIGTERM or `--duration-s`; returns the exit code.
pub fn run(args: &CanDeviceArgs) -> Result<u8, Box<dyn std::error::Error>> {
    let loaded = args.config.load()?;
    let config = &loaded.config;
    let mut can = config.can_config();
    can.interface = args.iface.clone();
    let seed = args.seed.unwrap_or(config.sim.seed);
    let emulator = emulator_of(args, config, &can, seed)?;
    let codec = lathe_hal::can::Codec::new(&can).map_err(|e| format!("CAN config: {e}"))?;
    let consumed = consumed_ids(&codec);
    let io = SocketIo::open(&SocketSetup {
        interface: &can.interface,
        fd: can.fd,
        receive_ids: Some(&consumed),
        error_mask: 0,
        time_dilation: can.time_dilation,
    })?;
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    ctrlc::set_handler(move || flag.store(true, Ordering::Release))
        .map_err(|e| format!("installing signal handlers: {e}"))?;
    let sync_id = codec.cob_id(MessageKind::Sync);
    let mut runner = Runner {
        io,
        emulator,
        actions: Vec::with_capacity(64),
        sync_id,
        enobufs_iface: args.enobufs_iface.clone(),
        tc: None,
        block_outcome: None,
        send_errors: 0,
        last_sync_ns: None,
        sync_intervals_us: Vec::new(),
        answer_latencies_us: Vec::new(),
    };
    tracing::info!(
        "CAN device emulator on {}: probe node {:#04x}, amplifier node {:#04x}, plant seed {seed}",
        can.interface,
        can.probe_node_id,
        can.amplifier_node_id
    );
    if let Some(priority) = args.realtime_priority {
        match lathe_control::sched::set_fifo(priority) {
            Ok(()) => tracing::info!("emulator under SCHED_FIFO priority {priority}"),
            Err(e) => tracing::warn!("--realtime-priority: {e}; running without it"),
        }
    }
    serve(&mut runner, &stop, args.duration, can.time_dilation)?;
    runner.finish_tc();
    let report = runner.emulator.report();
    tracing::info!(
        "stopped after {} SYNCs, {} plant ticks, last command {:?} N (enabled: {})",
        report.syncs,
        report.plant_steps,
        report.last_command_force_N,
        report.last_command_enabled
    );
    if let Some(path) = &args.trace {
        write_trace(path, runner.emulator.trace().unwrap_or(&[]))?;
    }
    if let Some(path) = &args.summary {
        let summary = DeviceSummary {
            interface: can.interface.clone(),
            config: loaded.source_name.clone(),
            seed,
            loop_rate_hz: config.controller.loop_rate_hz,
            faults_requested: args.faults(),
            depth_ramp_mm: args.depth_ramp_mm,
            ramp_s: args.ramp_s,
            report,
            send_errors: runner.send_errors,
            sync_interval_us: TimingUs::of(&mut runner.sync_intervals_us),
            answer_latency_us: TimingUs::of(&mut runner.answer_latencies_us),
            transmit_queue_block: runner.block_outcome.clone(),
        };
        let json = serde_json::to_string_pretty(&summary)?;
        std::fs::write(path, json + "\n")
            .map_err(|e| format!("writing {}: {e}", path.display()))?;
    }
    Ok(0)
}

/// The event loop: frames as they come, heartbeats when due, the stop flag every 50 ms of wall
/// time (`time_dilation`: the io's clock runs that many times slower).
fn serve(
    runner: &mut Runner,
    stop: &AtomicBool,
    duration_s: Option<f64>,
    time_dilation: u32,
) -> Result<(), String> {
    let stop_poll_ns = STOP_POLL_NS / u64::from(time_dilation.max(1));
    let start = runner.io.now_ns();
    let end_ns = duration_s.map(|d| start.saturating_add((d.max(0.0) * 1e9) as u64));
    runner.emulator.boot(start, &mut runner.actions);
    runner.perform(None);
    while !stop.load(Ordering::Acquire) {
        runner.drain()?;
        let now = runner.io.now_ns();
        if end_ns.is_some_and(|end| now >= end) {
            break;
        }
        runner.emulator.on_time(now, &mut runner.actions);
        runner.perform(None);
        let wake = runner
            .emulator
            .next_deadline_ns()
            .min(now + stop_poll_ns)
            .min(end_ns.unwrap_or(u64::MAX));
        runner.io.wait_until(wake).map_err(|errno| {
            format!(
                "CAN interface {:?}: waiting for frames: {}",
                runner.io.interface(),
                std::io::Error::from_raw_os_error(errno)
            )
        })?;
    }
    Ok(())
}

fn write_trace(path: &Path, trace: &[[f64; AXES]]) -> Result<(), String> {
    use std::fmt::Write as _;
    let mut text = String::with_capacity(trace.len() * 48 + 64);
    text.push_str("tick,displacement_radial_m,displacement_tangential_m\n");
    for (k, x) in trace.iter().enumerate() {
        let _ = writeln!(text, "{k},{:e},{:e}", x[0], x[1]);
    }
    std::fs::write(path, text).map_err(|e| format!("writing {}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_emulator_receives_only_what_its_nodes_consume() {
        let can = lathe_hal::can::CanConfig::default();
        let codec = lathe_hal::can::Codec::new(&can).expect("valid");
        let ids = consumed_ids(&codec);
        assert_eq!(ids, [0x080, 0x220, 0x000]);
        // Not its own frames (TPDO, heartbeats, EMCY), nor anything else on the bus.
        for id in [0x190, 0x710, 0x720, 0x090, 0x0A0, 0x123] {
            assert!(!ids.contains(&id), "{id:#x}");
        }
    }
}

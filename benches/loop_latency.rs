//! The daemon's control loop at 10 kHz with SCHED_FIFO for 10 s on the simulated lathe, with
//! the chatter detector's thread on and then off (its cost to the loop's timing), then
//! `cyclictest` (Debian package rt-tests) at the same interval and priority in the same run:
//! missed deadlines and wake-latency percentiles side by side. A benchmark, not a test: it
//! reports, it does not assert (a non-RT kernel misses deadlines; the figures say how often).
//!
//! `cargo bench --bench loop_latency` (env LOOP_BENCH_SECONDS to change the 10 s). Needs root or
//! LimitRTPRIO for FIFO; installs rt-tests with apt-get when cyclictest is missing and it can.

use lathe_avc::config::{ChatterAction, embedded_default};
use lathe_avc::realtime::daemon::{RunOptions, run};
use std::process::Command;

fn main() {
    let seconds: f64 = std::env::var("LOOP_BENCH_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10.0);
    let loaded = match embedded_default() {
        Ok(l) => l,
        Err(e) => return eprintln!("{e}"),
    };
    let interval_us = (1e6 / loaded.config.controller.loop_rate_hz).round() as u64;
    let priority = loaded.config.realtime.priority;
    println!(
        "== lathe-avc control loop: {interval_us} us period, SCHED_FIFO {priority}, {seconds} s, simulated lathe"
    );
    for action in [ChatterAction::Alarm, ChatterAction::Off] {
        let mut loaded = loaded.clone();
        loaded.config.supervisor.chatter_action = action;
        println!(
            "-- chatter detector: supervisor.chatter_action = {:?}",
            action.as_str()
        );
        run_loop(&loaded, seconds);
    }
    println!("== cyclictest -m -p {priority} -i {interval_us} -D {seconds}s -t 1 -h 20000");
    match cyclictest(priority, interval_us, seconds) {
        Ok(h) => println!(
            "loops {}  wake latency us: p50 {}  p99 {}  p99.9 {}  max {}  (overflows beyond 20 ms: {})",
            h.total,
            h.quantile(0.5),
            h.quantile(0.99),
            h.quantile(0.999),
            h.max_us,
            h.overflows
        ),
        Err(e) => println!("cyclictest not run: {e}"),
    }
}

/// The daemon's loop for `seconds`: its cycles, misses, wake latency and compute time.
fn run_loop(loaded: &lathe_avc::config::LoadedConfig, seconds: f64) {
    let options = RunOptions {
        duration_s: Some(seconds),
        ..RunOptions::default()
    };
    match run(loaded, &options) {
        Ok(s) => {
            let w = &s.wake_latency_us;
            let c = &s.compute_time_us;
            println!(
                "cycles {}  missed deadlines {} ({:.4} %)  realtime granted {}",
                s.cycles,
                s.missed_deadlines,
                100.0 * s.missed_deadlines as f64 / (s.cycles + s.missed_deadlines).max(1) as f64,
                s.realtime_granted
            );
            println!(
                "wake latency us: p50 {:.1}  p99 {:.1}  p99.9 {:.1}  max {:.1}",
                w.p50, w.p99, w.p999, w.max
            );
            println!(
                "compute time us: p50 {:.2}  p99 {:.2}  p99.9 {:.2}  max {:.2}",
                c.p50, c.p99, c.p999, c.max
            );
            if let Some(ch) = &s.chatter {
                println!(
                    "chatter detector: {} samples, {} dropped, episodes {} / {}",
                    ch.samples,
                    ch.dropped,
                    ch.episodes[0].len(),
                    ch.episodes[1].len()
                );
            }
        }
        Err(e) => println!("the loop did not run: {e}"),
    }
}

struct CyclicHistogram {
    counts: Vec<u64>,
    total: u64,
    max_us: u64,
    overflows: u64,
}

impl CyclicHistogram {
    fn quantile(&self, q: f64) -> u64 {
        let rank = (q * self.total as f64).ceil() as u64;
        let mut seen = 0;
        for (us, &c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return us as u64;
            }
        }
        self.max_us
    }
}

fn ensure_cyclictest() -> Result<(), String> {
    if Command::new("cyclictest").arg("--help").output().is_ok() {
        return Ok(());
    }
    let ok = Command::new("apt-get")
        .args(["install", "-y", "rt-tests"])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if ok {
        Ok(())
    } else {
        Err("cyclictest is not installed and `apt-get install -y rt-tests` failed".into())
    }
}

fn cyclictest(priority: i32, interval_us: u64, seconds: f64) -> Result<CyclicHistogram, String> {
    ensure_cyclictest()?;
    let out = Command::new("cyclictest")
        .args(["-m", "-q", "-t", "1", "-h", "20000"])
        .arg(format!("-p{priority}"))
        .arg(format!("-i{interval_us}"))
        .arg(format!("-D{}", seconds.ceil() as u64))
        .output()
        .map_err(|e| format!("running cyclictest: {e}"))?;
    let text = String::from_utf8_lossy(&out.stdout);
    let mut h = CyclicHistogram {
        counts: vec![0; 20_000],
        total: 0,
        max_us: 0,
        overflows: 0,
    };
    for line in text.lines() {
        let mut parts = line.split_whitespace();
        match (parts.next(), parts.next(), parts.next()) {
            (Some(us), Some(count), None) if !us.starts_with('#') => {
                if let (Ok(us), Ok(count)) = (us.parse::<usize>(), count.parse::<u64>())
                    && us < h.counts.len()
                {
                    h.counts[us] += count;
                    h.total += count;
                }
            }
            _ if line.starts_with("# Max Latencies:") => {
                h.max_us = line
                    .rsplit(' ')
                    .next()
                    .and_then(|v| v.trim().parse().ok())
                    .unwrap_or(0)
            }
            _ if line.starts_with("# Histogram Overflows:") => {
                h.overflows = line
                    .rsplit(' ')
                    .next()
                    .and_then(|v| v.trim().parse().ok())
                    .unwrap_or(0)
            }
            _ => {}
        }
    }
    if h.total == 0 {
        return Err(format!(
            "no histogram in cyclictest's output (exit {:?}): {}",
            out.status.code(),
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    h.total += h.overflows;
    Ok(h)
}

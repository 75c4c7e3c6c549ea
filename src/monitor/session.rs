//! The monitor's output side: sequence accounting, notices, and the outputs of each mode (JSON
//! lines, status lines, the live scope, the CSV record).

use super::rate::RateMeter;
use super::scope::{LinkStatus, Scope, chatter_banner};
use super::terminal::{Input, Key, Keyboard, terminal_gone};
use super::{Message, Mode, MonitorArgs};
use lathe_control::clock::monotonic_ns;
use lathe_telemetry::record::{CsvRecorder, json_line};
use lathe_telemetry::service::event_id;
use lathe_telemetry::{
    GapTracker, Observation, Received, TelemetryError, TelemetrySample,
    sample::{AXIS_NAMES, FLAG_CHATTER, state_name},
};
use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::Duration;

/// Scope window, samples (0.2 s at 10 kHz; `+`/`-` change it).
const SCOPE_WINDOW_SAMPLES: usize = 2000;
/// A registered publisher silent for this long gets a notice, s.
const STALE_AFTER_S: f64 = 1.0;
/// Scope frame period.
const FRAME_PERIOD: Duration = Duration::from_millis(33);

/// The monitor's output side.
pub(super) struct Session {
    service: String,
    mode: Mode,
    count: Option<u64>,
    deadline_ns: Option<u64>,
    gaps: GapTracker,
    csv: Option<CsvRecorder>,
    out: std::io::BufWriter<std::io::Stdout>,
    link: (bool, usize),
    latest: Option<TelemetrySample>,
    rate: RateMeter,
    scope: Option<Scope>,
    stdout_closed: bool,
    stale_noted: bool,
    /// The scope's key input (scope mode only).
    pub(super) keyboard: Option<Keyboard>,
    /// Why the monitor stopped by itself, when not by count, timeout or signal.
    ended_by: Option<&'static str>,
}

/// [`Session::ended_by`] when the scope's terminal went away.
const TERMINAL_GONE: &str = "the terminal closed (end of file or hangup)";

impl Session {
    pub(super) fn new(
        args: &MonitorArgs,
        service: String,
        mode: Mode,
    ) -> Result<Self, TelemetryError> {
        let csv = args.csv.as_deref().map(CsvRecorder::create).transpose()?;
        let link = LinkStatus {
            service: service.clone(),
            ..LinkStatus::default()
        };
        Ok(Self {
            service,
            mode,
            count: args.count,
            deadline_ns: args.timeout_s.map(|s| monotonic_ns() + (s * 1e9) as u64),
            gaps: GapTracker::new(),
            csv,
            out: std::io::BufWriter::with_capacity(1 << 16, std::io::stdout()),
            link: (false, 0),
            latest: None,
            rate: RateMeter::default(),
            scope: (mode == Mode::Scope).then(|| Scope::new(SCOPE_WINDOW_SAMPLES, link)),
            stdout_closed: false,
            stale_noted: false,
            keyboard: None,
            ended_by: None,
        })
    }

    fn done(&self) -> bool {
        self.stdout_closed
            || self.count.is_some_and(|n| self.gaps.received >= n)
            || self.deadline_ns.is_some_and(|d| monotonic_ns() >= d)
    }

    /// JSON or status lines: block on the channel with a short timeout.
    pub(super) fn run_lines(
        &mut self,
        rx: &Receiver<Message>,
        stop: &AtomicBool,
    ) -> Result<(), TelemetryError> {
        let mut next_status_ns = monotonic_ns() + 1_000_000_000;
        while !stop.load(Ordering::Acquire) && !self.done() {
            match rx.recv_timeout(Duration::from_millis(50)) {
                Ok(m) => self.handle(m)?,
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => break,
            }
            while !self.done()
                && let Ok(m) = rx.try_recv()
            {
                self.handle(m)?;
            }
            self.flush_stdout();
            if self.mode == Mode::Status && monotonic_ns() >= next_status_ns {
                next_status_ns += 1_000_000_000;
                self.status_line();
            }
        }
        Ok(())
    }

    /// The live scope: drain, handle keys, draw, at about 30 frames per second.
    pub(super) fn run_scope(
        &mut self,
        rx: &Receiver<Message>,
        stop: &AtomicBool,
    ) -> Result<(), TelemetryError> {
        let mut terminal = ratatui::try_init().map_err(|source| TelemetryError::Io {
            context: "starting the terminal scope".into(),
            source,
        })?;
        let result = self.scope_loop(&mut terminal, rx, stop);
        ratatui::restore();
        result
    }

    fn scope_loop(
        &mut self,
        terminal: &mut ratatui::DefaultTerminal,
        rx: &Receiver<Message>,
        stop: &AtomicBool,
    ) -> Result<(), TelemetryError> {
        while !stop.load(Ordering::Acquire) && !self.done() {
            while !self.done()
                && let Ok(m) = rx.try_recv()
            {
                self.handle(m)?;
            }
            if !self.handle_keys() {
                break;
            }
            if let Some(scope) = &mut self.scope {
                scope.rate_per_s = self.rate.per_s();
                let gaps = &self.gaps;
                if let Err(source) = terminal.draw(|f| scope.draw(f, gaps)) {
                    if terminal_gone(&source) {
                        self.ended_by = Some(TERMINAL_GONE);
                        break;
                    }
                    return Err(TelemetryError::Io {
                        context: "drawing the terminal scope".into(),
                        source,
                    });
                }
            }
        }
        Ok(())
    }

    /// Waits up to one frame for keys and applies them; false to quit (a quit key, or the
    /// terminal is gone: end-of-file or hangup).
    fn handle_keys(&mut self) -> bool {
        let Some(keyboard) = &mut self.keyboard else {
            std::thread::sleep(FRAME_PERIOD);
            return true;
        };
        let keys = match keyboard.wait(FRAME_PERIOD) {
            Input::Keys(keys) => keys,
            Input::Nothing => return true,
            Input::Closed => {
                self.ended_by = Some(TERMINAL_GONE);
                return false;
            }
        };
        let Some(scope) = &mut self.scope else {
            return true;
        };
        for key in keys {
            match key {
                Key::Quit => return false,
                Key::Pause => scope.paused = !scope.paused,
                Key::ZoomIn => scope.zoom(2.0),
                Key::ZoomOut => scope.zoom(0.5),
            }
        }
        true
    }

    fn handle(&mut self, m: Message) -> Result<(), TelemetryError> {
        match m {
            Message::Link {
                attached,
                publishers,
            } => self.on_link(attached, publishers),
            Message::Log(line) => self.notice(line),
            Message::Received(Received::Attached) => {
                self.notice(format!("attached to telemetry service {:?}", self.service));
            }
            Message::Received(Received::Event(id)) => {
                self.notice(format!("event: {} (id {id})", event_id::name(id)));
            }
            Message::Received(Received::Sample(s)) => self.on_sample(&s)?,
        }
        Ok(())
    }

    fn on_link(&mut self, attached: bool, publishers: usize) {
        let was = self.link;
        self.link = (attached, publishers);
        if publishers > 0 && !self.stale_noted && self.rate.silent_for_s() > STALE_AFTER_S {
            self.stale_noted = true;
            self.notice(format!(
                "no samples for {STALE_AFTER_S} s although a publisher is registered (daemon stalled or killed?)"
            ));
        }
        if was.0 && was.1 > 0 && publishers == 0 {
            self.notice("the publisher left (daemon stopped or died); waiting for it".into());
        }
        if let Some(scope) = &mut self.scope {
            scope.link.attached = attached;
            scope.link.publishers = publishers;
        }
    }

    fn on_sample(&mut self, s: &TelemetrySample) -> Result<(), TelemetryError> {
        match self.gaps.observe(s) {
            Observation::Gap(r) => self.notice(format!(
                "gap: sequence {}..={} missing ({} samples; ring drops so far {})",
                r.first,
                r.last,
                r.len(),
                s.dropped_samples
            )),
            Observation::Restart { previous_run_id } => {
                self.notice(format!(
                    "publisher restarted: run {previous_run_id} -> {}, sequence {}",
                    s.run_id, s.sequence
                ));
                if let Some(scope) = &mut self.scope {
                    scope.clear();
                }
            }
            Observation::Duplicate => self.notice(format!("duplicate sequence {}", s.sequence)),
            Observation::First | Observation::InOrder => {}
        }
        self.note_state_change(s);
        self.note_chatter(s);
        self.rate.tick();
        self.stale_noted = false;
        self.latest = Some(*s);
        if let Some(csv) = &mut self.csv {
            csv.write(s)?;
        }
        if self.mode == Mode::Json {
            self.print(&json_line(s));
        }
        if let Some(scope) = &mut self.scope {
            scope.push(s);
        }
        Ok(())
    }

    fn note_state_change(&mut self, s: &TelemetrySample) {
        let changed = self.latest.is_none_or(|l| {
            l.state != s.state || l.fault_code != s.fault_code || l.run_id != s.run_id
        });
        if changed {
            let fault = match s.fault_code {
                0 => "fault code 0".to_string(),
                code => format!(
                    "fault code {code}: {}",
                    lathe_control::fault_code_reason(code)
                ),
            };
            self.notice(format!(
                "controller {} ({fault}) at cycle {}",
                state_name(s.state),
                s.cycle
            ));
        }
    }

    /// A notice at each chatter episode's start and end ([`FLAG_CHATTER`] set or cleared on an
    /// axis between two samples of a run).
    fn note_chatter(&mut self, s: &TelemetrySample) {
        let Some(l) = self.latest.filter(|l| l.run_id == s.run_id) else {
            return;
        };
        for (i, name) in AXIS_NAMES.iter().enumerate() {
            let (was, now) = (&l.axes[i], &s.axes[i]);
            match (was.flags & FLAG_CHATTER != 0, now.flags & FLAG_CHATTER != 0) {
                (false, true) => self.notice(format!(
                    "chatter on the {name} axis: {:.0} Hz, severity {:.1} at cycle {}",
                    now.chatter_frequency_hz, now.chatter_severity, s.cycle
                )),
                (true, false) => self.notice(format!(
                    "chatter on the {name} axis ended ({:.0} Hz, severity {:.1}) at cycle {}",
                    was.chatter_frequency_hz, was.chatter_severity, s.cycle
                )),
                _ => {}
            }
        }
    }

    /// A live notice: the scope's event log, else stderr.
    fn notice(&mut self, line: String) {
        match &mut self.scope {
            Some(scope) => scope.event(line),
            None => eprintln!("monitor: {line}"),
        }
    }

    fn print(&mut self, line: &str) {
        if self.stdout_closed {
            return;
        }
        if writeln!(self.out, "{line}").is_err() {
            self.stdout_closed = true;
        }
    }

    fn flush_stdout(&mut self) {
        if self.out.flush().is_err() {
            self.stdout_closed = true;
        }
    }

    fn status_line(&mut self) {
        let line = match &self.latest {
            None => format!(
                "{}: {}, no samples yet",
                self.service,
                if self.link.0 {
                    "attached"
                } else {
                    "waiting for the service"
                }
            ),
            Some(s) => format!(
                "{}: {} fault {} | run {} seq {} | {:.0} samples/s | gaps {} missing {} ring drops {} restarts {} | wake {:.1} us compute {:.1} us missed {} | publishers {}",
                self.service,
                state_name(s.state),
                s.fault_code,
                s.run_id,
                s.sequence,
                self.rate.per_s(),
                self.gaps.gaps,
                self.gaps.missing,
                self.gaps.ring_drops(),
                self.gaps.restarts,
                f64::from(s.wake_latency_ns) / 1e3,
                f64::from(s.compute_ns) / 1e3,
                s.missed_deadlines,
                self.link.1
            ),
        };
        let banner = self.latest.as_ref().and_then(chatter_banner);
        match banner {
            Some(banner) => self.print(&format!("{line} | {banner}")),
            None => self.print(&line),
        }
        self.flush_stdout();
    }

    /// Flushes the outputs and prints the gap report on stderr.
    pub(super) fn finish(&mut self) -> Result<(), TelemetryError> {
        self.flush_stdout();
        if let Some(csv) = &mut self.csv {
            csv.flush()?;
        }
        if let Some(why) = self.ended_by {
            eprintln!("monitor: stopped: {why}");
        }
        eprint!("monitor: {}", self.gaps.report());
        Ok(())
    }

    /// With `--count` and `--timeout-s`, not reaching the count in time is an error.
    pub(super) fn check_count(&self) -> Result<(), Box<dyn std::error::Error>> {
        let timed_out = self.deadline_ns.is_some_and(|d| monotonic_ns() >= d);
        match self.count {
            Some(n) if timed_out && self.gaps.received < n => Err(format!(
                "received {} of the {n} samples asked for within --timeout-s",
                self.gaps.received
            )
            .into()),
            _ => Ok(()),
        }
    }
}

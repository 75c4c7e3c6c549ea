//! `lathe-avc monitor`: subscribe to the daemon's live telemetry.
//!
//! A receive thread owns the iceoryx2 ports (they are not `Send`), drains the subscriber every
//! millisecond into an unbounded channel, and so keeps the subscriber's shared-memory buffer
//! empty whatever the output side does (slow terminal, CSV disk). The main thread accounts for
//! sequence gaps and writes the outputs:
//! * `--json`: one JSON object per sample on stdout;
//! * on a terminal (and not `--json`): the live scope;
//! * otherwise: a one-line status per second on stdout;
//! * `--csv FILE`: every sample also goes to FILE, in any mode.
//!
//! Live notices (attach, gaps, restarts, events) go to stderr (or the scope's event log), and
//! the gap report is printed to stderr at the end.

use crate::cli_args::{output_file, positive_seconds};
use crate::config::TelemetryConfig;
use crate::telemetry::scope::{LinkStatus, Scope};
use lathe_control::clock::{monotonic_ns, sleep_until_ns};
use lathe_telemetry::record::{CsvRecorder, json_line};
use lathe_telemetry::service::event_id;
use lathe_telemetry::{
    GapTracker, Observation, Received, ReceiverConfig, TelemetryError, TelemetryReceiver,
    TelemetrySample, sample::state_name,
};
use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender};
use std::thread::JoinHandle;
use std::time::Duration;

/// Arguments of `monitor`.
#[derive(Debug, Clone, clap::Args)]
pub struct MonitorArgs {
    /// iceoryx2 service name (default: `telemetry.service_name` of --config, else
    /// "lathe-avc/telemetry").
    #[arg(long, value_name = "NAME")]
    pub service: Option<String>,
    /// Take the service name (`telemetry.service_name`) from this configuration file (without
    /// it and without --service: "lathe-avc/telemetry", the default the daemon uses).
    #[arg(long, short = 'c', value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Record every sample to FILE (CSV, one row per sample, units in the header). Its
    /// directory must exist.
    #[arg(long, value_name = "FILE", value_parser = output_file)]
    pub csv: Option<PathBuf>,
    /// Print one JSON object per sample on stdout.
    #[arg(long)]
    pub json: bool,
    /// Stop after N samples.
    #[arg(long, value_name = "N")]
    pub count: Option<u64>,
    /// Stop after S seconds, in every mode (an error if `--count` was not reached by then).
    #[arg(long = "timeout-s", value_name = "S", value_parser = positive_seconds,
          allow_negative_numbers = true)]
    pub timeout_s: Option<f64>,
}

/// How often the receive thread drains the subscriber, ns.
const RECEIVE_PERIOD_NS: u64 = 1_000_000;
/// How often the receive thread reports the link status, ns.
const LINK_REPORT_PERIOD_NS: u64 = 100_000_000;
/// Scope window, samples (0.2 s at 10 kHz; `+`/`-` change it).
const SCOPE_WINDOW_SAMPLES: usize = 2000;
/// A registered publisher silent for this long gets a notice, s.
const STALE_AFTER_S: f64 = 1.0;
/// Scope frame period.
const FRAME_PERIOD: Duration = Duration::from_millis(33);

/// What the receive thread sends (samples by value: no allocation per sample).
#[allow(clippy::large_enum_variant)]
#[derive(Debug)]
enum Message {
    Received(Received),
    Link {
        attached: bool,
        publishers: usize,
    },
    /// A log line while the scope owns the terminal.
    Log(String),
}

/// Output mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    Json,
    Scope,
    Status,
}

/// Runs the monitor until `--count`, `--timeout-s`, SIGINT, SIGTERM or SIGHUP (exit 0), or in
/// the scope `q`, Esc, Ctrl-C, or the end of its terminal (end-of-file or hangup: exit 0).
pub fn run(args: &MonitorArgs) -> Result<(), Box<dyn std::error::Error>> {
    let service = service_name(args)?;
    lathe_telemetry::service::service_names(&service)?;
    let stop = Arc::new(AtomicBool::new(false));
    install_ctrlc(&stop);
    // The scope needs a terminal to draw on (stdout) and one to read keys from: stdin when it
    // is a terminal, else the controlling terminal, as crossterm's raw mode takes them.
    let keyboard = if !args.json && std::io::stdout().is_terminal() {
        Keyboard::open()
    } else {
        None
    };
    let mode = if args.json {
        Mode::Json
    } else if keyboard.is_some() {
        Mode::Scope
    } else {
        Mode::Status
    };
    let mut session = Session::new(args, service.clone(), mode)?;
    session.keyboard = keyboard;
    let (tx, rx) = mpsc::channel();
    // Log lines on stderr would scribble over the scope: while it runs, the log writer gives
    // them to the scope's event log instead (set before any thread logs; the guard puts them
    // back on stderr when dropped, also on an early return).
    let capture = match mode {
        Mode::Scope => {
            let tx = tx.clone();
            Some(crate::logging::redirect(Box::new(move |line| {
                tx.send(Message::Log(strip_ansi(&line))).is_ok()
            })))
        }
        _ => None,
    };
    let receiver = spawn_receiver(service, tx, Arc::clone(&stop))?;
    let outcome = match mode {
        Mode::Scope => session.run_scope(&rx, &stop),
        _ => session.run_lines(&rx, &stop),
    };
    drop(capture);
    stop.store(true, Ordering::Release);
    let receiver_result = receiver.join();
    session.finish()?;
    outcome?;
    receiver_result.map_err(|_| TelemetryError::ThreadPanicked("the monitor receive"))??;
    session.check_count()
}

fn service_name(args: &MonitorArgs) -> Result<String, Box<dyn std::error::Error>> {
    if let Some(s) = &args.service {
        return Ok(s.clone());
    }
    if let Some(path) = &args.config {
        return Ok(crate::config::load_file(path)?
            .config
            .telemetry
            .service_name);
    }
    Ok(TelemetryConfig::default().service_name)
}

fn install_ctrlc(stop: &Arc<AtomicBool>) {
    let stop = Arc::clone(stop);
    if let Err(e) = ctrlc::set_handler(move || stop.store(true, Ordering::Release)) {
        tracing::debug!("no Ctrl-C handler for the monitor: {e}");
    }
}

/// The receive thread: makes the receiver on itself, polls every millisecond until `stop`.
fn spawn_receiver(
    service: String,
    tx: Sender<Message>,
    stop: Arc<AtomicBool>,
) -> Result<JoinHandle<Result<(), TelemetryError>>, TelemetryError> {
    std::thread::Builder::new()
        .name("monitor-rx".into())
        .spawn(move || {
            let config = ReceiverConfig::new(&service, "lathe-avc-monitor");
            let result = TelemetryReceiver::new(config)
                .and_then(|mut receiver| receive_loop(&mut receiver, &tx, &stop));
            if let Err(e) = &result {
                let _ = tx.send(Message::Log(format!(
                    "the receive thread stopped: {}",
                    crate::report::error_chain(e)
                )));
            }
            result
        })
        .map_err(|source| TelemetryError::Thread {
            what: "the monitor receive",
            source,
        })
}

fn receive_loop(
    receiver: &mut TelemetryReceiver,
    tx: &Sender<Message>,
    stop: &AtomicBool,
) -> Result<(), TelemetryError> {
    let mut deadline_ns = monotonic_ns();
    let mut next_link_ns = deadline_ns;
    while !stop.load(Ordering::Acquire) {
        let mut gone = false;
        receiver.poll(&mut |r| gone |= tx.send(Message::Received(r)).is_err())?;
        if deadline_ns >= next_link_ns {
            next_link_ns = deadline_ns + LINK_REPORT_PERIOD_NS;
            let link = Message::Link {
                attached: receiver.is_attached(),
                publishers: receiver.publishers(),
            };
            gone |= tx.send(link).is_err();
        }
        if gone {
            break;
        }
        deadline_ns = (deadline_ns + RECEIVE_PERIOD_NS).max(monotonic_ns());
        sleep_until_ns(deadline_ns);
    }
    Ok(())
}

/// The monitor's output side.
struct Session {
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
    keyboard: Option<Keyboard>,
    /// Why the monitor stopped by itself, when not by count, timeout or signal.
    ended_by: Option<&'static str>,
}

/// [`Session::ended_by`] when the scope's terminal went away.
const TERMINAL_GONE: &str = "the terminal closed (end of file or hangup)";

impl Session {
    fn new(args: &MonitorArgs, service: String, mode: Mode) -> Result<Self, TelemetryError> {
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
    fn run_lines(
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
    fn run_scope(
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
            self.notice(format!(
                "controller {} (fault code {}) at cycle {}",
                state_name(s.state),
                s.fault_code,
                s.cycle
            ));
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
        self.print(&line);
        self.flush_stdout();
    }

    /// Flushes the outputs and prints the gap report on stderr.
    fn finish(&mut self) -> Result<(), TelemetryError> {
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
    fn check_count(&self) -> Result<(), Box<dyn std::error::Error>> {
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

/// Samples per second, measured over one-second windows; until the first window is complete,
/// over the samples so far (so the first status line does not say 0 while samples arrive).
#[derive(Debug, Default)]
struct RateMeter {
    window_start_ns: u64,
    last_ns: u64,
    count: u64,
    per_s: Option<f64>,
}

impl RateMeter {
    /// Time since the last sample (since start when none came), s.
    fn silent_for_s(&self) -> f64 {
        if self.last_ns == 0 {
            return 0.0;
        }
        monotonic_ns().saturating_sub(self.last_ns) as f64 / 1e9
    }

    /// The rate now.
    fn per_s(&self) -> f64 {
        self.per_s_at(monotonic_ns())
    }

    /// The rate at `now_ns`; 0 once no sample came for two seconds.
    fn per_s_at(&self, now_ns: u64) -> f64 {
        if self.last_ns == 0 || now_ns.saturating_sub(self.last_ns) > 2_000_000_000 {
            return 0.0;
        }
        if let Some(r) = self.per_s {
            return r;
        }
        // The first window: the intervals between the samples seen so far.
        let elapsed = self.last_ns.saturating_sub(self.window_start_ns);
        if self.count >= 2 && elapsed > 0 {
            (self.count - 1) as f64 * 1e9 / elapsed as f64
        } else {
            0.0
        }
    }

    fn tick(&mut self) {
        self.tick_at(monotonic_ns());
    }

    fn tick_at(&mut self, now: u64) {
        self.last_ns = now;
        if self.window_start_ns == 0 {
            self.window_start_ns = now;
        }
        self.count += 1;
        let elapsed = now - self.window_start_ns;
        if elapsed >= 1_000_000_000 {
            self.per_s = Some(self.count as f64 * 1e9 / elapsed as f64);
            self.window_start_ns = now;
            self.count = 0;
        }
    }
}

/// A key of the scope.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Key {
    /// `q`, Esc, Ctrl-C.
    Quit,
    /// `p`, space.
    Pause,
    /// `+`.
    ZoomIn,
    /// `-`.
    ZoomOut,
}

/// What a wait on the keyboard found.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Input {
    /// Keys were typed.
    Keys(Vec<Key>),
    /// Nothing within the wait (or a signal interrupted it).
    Nothing,
    /// The terminal is gone: end of file, hangup or an error. Nothing more will come.
    Closed,
}

/// The scope's keyboard: the terminal crossterm puts into raw mode (stdin when it is a terminal,
/// else /dev/tty), read with poll(2) and read(2) here rather than by crossterm's event reader,
/// which loops for ever on a terminal that reads end-of-file (a hung-up terminal: read(2)
/// returns 0 at once, every time). Here end-of-file, hangup and errors end the scope.
struct Keyboard {
    fd: libc::c_int,
    /// /dev/tty when stdin is not a terminal (closed on drop).
    _tty: Option<std::fs::File>,
}

impl Keyboard {
    /// The terminal to read keys from, or `None` when there is none.
    fn open() -> Option<Self> {
        use std::os::fd::AsRawFd;
        if std::io::stdin().is_terminal() {
            return Some(Self {
                fd: libc::STDIN_FILENO,
                _tty: None,
            });
        }
        let tty = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open("/dev/tty")
            .ok()?;
        Some(Self {
            fd: tty.as_raw_fd(),
            _tty: Some(tty),
        })
    }

    /// Waits up to `timeout` for input.
    fn wait(&mut self, timeout: Duration) -> Input {
        let mut pfd = libc::pollfd {
            fd: self.fd,
            events: libc::POLLIN,
            revents: 0,
        };
        let ms = libc::c_int::try_from(timeout.as_millis()).unwrap_or(libc::c_int::MAX);
        // SAFETY: one valid pollfd.
        let ready = unsafe { libc::poll(&mut pfd, 1, ms) };
        if ready < 0 {
            let e = std::io::Error::last_os_error();
            return if e.kind() == std::io::ErrorKind::Interrupted {
                Input::Nothing
            } else {
                Input::Closed
            };
        }
        if ready == 0 {
            return Input::Nothing;
        }
        if pfd.revents & (libc::POLLHUP | libc::POLLERR | libc::POLLNVAL) != 0 {
            return Input::Closed;
        }
        let mut buf = [0u8; 256];
        // SAFETY: reads at most `buf.len()` bytes into `buf`.
        let n = unsafe { libc::read(self.fd, buf.as_mut_ptr().cast(), buf.len()) };
        match n {
            0 => Input::Closed,
            n if n < 0 => match std::io::Error::last_os_error().kind() {
                std::io::ErrorKind::Interrupted | std::io::ErrorKind::WouldBlock => Input::Nothing,
                _ => Input::Closed,
            },
            n => Input::Keys(parse_keys(&buf[..n as usize])),
        }
    }
}

/// The scope's keys in raw-mode terminal input. Escape sequences (arrows, function keys) are
/// skipped; a lone ESC is the Esc key.
fn parse_keys(bytes: &[u8]) -> Vec<Key> {
    let mut keys = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        let b = bytes[i];
        i += 1;
        match b {
            b'q' | b'Q' | 0x03 => keys.push(Key::Quit),
            b'p' | b' ' => keys.push(Key::Pause),
            b'+' => keys.push(Key::ZoomIn),
            b'-' => keys.push(Key::ZoomOut),
            0x1b => match bytes.get(i) {
                // CSI: parameters, then a final byte in 0x40..=0x7e.
                Some(b'[') => {
                    i += 1;
                    while i < bytes.len() && !(0x40..=0x7e).contains(&bytes[i]) {
                        i += 1;
                    }
                    i += 1;
                }
                // SS3: one more byte (F1-F4, keypad).
                Some(b'O') => i += 2,
                _ => keys.push(Key::Quit),
            },
            _ => {}
        }
    }
    keys
}

/// Whether a terminal write failed because the terminal is gone (hung up, closed).
fn terminal_gone(e: &std::io::Error) -> bool {
    e.raw_os_error() == Some(libc::EIO)
        || matches!(
            e.kind(),
            std::io::ErrorKind::BrokenPipe | std::io::ErrorKind::UnexpectedEof
        )
}

/// Removes ANSI escape sequences (`ESC [ ... letter`).
fn strip_ansi(line: &str) -> String {
    let mut out = String::with_capacity(line.len());
    let mut chars = line.chars();
    while let Some(c) = chars.next() {
        if c != '\u{1b}' {
            out.push(c);
            continue;
        }
        for e in chars.by_ref() {
            if e.is_ascii_alphabetic() {
                break;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rate_is_known_before_the_first_full_second() {
        let mut rate = RateMeter::default();
        let start = 5_000_000_000_u64;
        // 10 kHz for half a second.
        for k in 0..5000_u64 {
            rate.tick_at(start + k * 100_000);
        }
        let now = start + 500_000_000;
        let r = rate.per_s_at(now);
        assert!((r - 10_000.0).abs() < 1.0, "rate {r} after 0.5 s at 10 kHz");
        // After whole windows: the last window's rate.
        for k in 5000..25_000_u64 {
            rate.tick_at(start + k * 100_000);
        }
        let r = rate.per_s_at(start + 2_500_000_000);
        assert!((r - 10_000.0).abs() < 10.0, "rate {r}");
        // Silence for more than two seconds: 0.
        assert_eq!(rate.per_s_at(start + 5_000_000_000), 0.0);
        assert_eq!(RateMeter::default().per_s_at(start), 0.0);
    }

    #[test]
    fn keys_parse_from_raw_terminal_input() {
        assert_eq!(parse_keys(b"q"), [Key::Quit]);
        assert_eq!(parse_keys(b"\x03"), [Key::Quit]);
        assert_eq!(parse_keys(b"\x1b"), [Key::Quit]);
        assert_eq!(
            parse_keys(b"p +-"),
            [Key::Pause, Key::Pause, Key::ZoomIn, Key::ZoomOut]
        );
        // Arrows and F1 are not Esc.
        assert_eq!(parse_keys(b"\x1b[A\x1b[1;5C\x1bOP+"), [Key::ZoomIn]);
        assert_eq!(parse_keys(b"xyz"), []);
    }
}

//! The threads around the loop: the real-time control thread's setup, the supervisor (systemd
//! notification, watchdog, duration, fault reset on SIGUSR1), the logger's stop.

use super::{DaemonError, Prepared};
use crate::config::RealtimeConfig;
use lathe_control::chatter_detector::ChatterShared;
use lathe_control::log_ring::LogProducer;
use lathe_control::sched::{RealtimeStatus, setup_current_thread};
use lathe_control::{ControlLoop, ControllerState, LoopShared, LoopStats, TelemetrySink};
use lathe_hal::{Hal, SetupError};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The control thread, set up for real time and waiting to be told whether to run the loop.
pub(super) struct ControlThread {
    /// Joins to the HAL and the loop's statistics (`None`: told not to run, or the backend
    /// would not activate).
    pub(super) handle: JoinHandle<Option<(Box<dyn Hal + Send>, LoopStats)>>,
    /// Activate the backend and run the loop (true) or stop the HAL safely (false).
    pub(super) go: SyncSender<bool>,
    /// After a true `go`: how the backend's activation went (the loop runs after an `Ok`).
    pub(super) activated: Receiver<Result<(), SetupError>>,
    /// What the thread's real-time setup achieved.
    pub(super) status: RealtimeStatus,
}

/// The loop the daemon runs: over the configured backend (activated on the control thread),
/// into the telemetry sink.
pub(super) type DaemonLoop = ControlLoop<Box<dyn Hal + Send>, Box<dyn TelemetrySink + Send>>;

/// The loop over the prepared backend and law, into `telemetry`; `passive`: it observes and
/// the command stays zero.
pub(super) fn daemon_loop(
    prepared: Prepared,
    telemetry: Box<dyn TelemetrySink + Send>,
    log: LogProducer,
    shared: &Arc<LoopShared>,
    passive: bool,
) -> DaemonLoop {
    let Prepared {
        hal,
        controller,
        supervisor,
        period_ns,
    } = prepared;
    let mut control_loop = ControlLoop::new(
        hal,
        controller,
        supervisor,
        telemetry,
        log,
        Arc::clone(shared),
        period_ns,
        64,
    );
    if passive {
        tracing::info!("passive: the loop observes, the command stays zero");
        control_loop.set_output_enabled(false);
    }
    control_loop
}

/// Spawns the control thread: it sets itself up for real time as `rt` asks and reports how
/// that went, then waits for the word (the daemon may refuse to run without real time). Told
/// to go, it activates the backend, reports that, and runs the loop at once: the devices start
/// only for a loop that will run, one cycle before its first read (ros2_control's
/// `on_activate` just before the first `read`), not before the seconds a memory lock can take.
pub(super) fn spawn_control_thread(
    mut control_loop: DaemonLoop,
    rt: RealtimeConfig,
) -> Result<ControlThread, DaemonError> {
    let (status_tx, status_rx) = sync_channel::<RealtimeStatus>(1);
    let (go, go_rx) = sync_channel::<bool>(1);
    let (activated_tx, activated) = sync_channel::<Result<(), SetupError>>(1);
    let handle = std::thread::Builder::new()
        .name("lathe-avc-rt".into())
        .stack_size(8 << 20)
        .spawn(move || -> Option<(Box<dyn Hal + Send>, LoopStats)> {
            let status = setup_current_thread(rt.priority, rt.cpu, rt.lock_memory);
            let _ = status_tx.send(status);
            let run = go_rx.recv().unwrap_or(false);
            let active = run && report(&activated_tx, control_loop.activate());
            if !active {
                let mut hal = control_loop.into_hal();
                let _ = hal.safe_stop();
                let _ = hal.deactivate();
                return None;
            }
            Some(control_loop.run(None))
        })
        .map_err(|e| DaemonError::Thread(format!("starting the control thread: {e}")))?;
    let status = status_rx.recv().map_err(|_| {
        DaemonError::Thread("the control thread died during real-time setup".into())
    })?;
    Ok(ControlThread {
        handle,
        go,
        activated,
        status,
    })
}

impl ControlThread {
    /// Gives the word: the loop runs unless real time was required and not had; then waits for
    /// the backend's activation. `backend` names it in the error.
    pub(super) fn start(
        &self,
        require_realtime: bool,
        backend: &'static str,
    ) -> Result<(), DaemonError> {
        let refuse = require_realtime && !self.status.is_realtime();
        let _ = self.go.send(!refuse);
        if refuse {
            return Err(DaemonError::RealtimeRefused(
                self.status.missing().join("; "),
            ));
        }
        match self.activated.recv() {
            Ok(Ok(())) => Ok(()),
            Ok(Err(source)) => Err(DaemonError::Hal {
                backend,
                stage: "activate",
                source,
            }),
            Err(_) => Err(DaemonError::Thread(
                "the control thread died activating the backend".into(),
            )),
        }
    }
}

/// Sends the activation's outcome to the daemon; whether the loop may run.
fn report(to: &SyncSender<Result<(), SetupError>>, activated: Result<(), SetupError>) -> bool {
    let ok = activated.is_ok();
    let _ = to.send(activated);
    ok
}

/// SIGUSR1 asks for a fault reset; the handler only stores a flag.
static RESET_SIGNAL: AtomicBool = AtomicBool::new(false);

extern "C" fn on_sigusr1(_: libc::c_int) {
    RESET_SIGNAL.store(true, Ordering::Release);
}

/// SIGINT and SIGTERM ask for a stop; the handler only stores a flag, which the supervisor
/// hands to the loop. One handler per process (a second daemon run in the same process, as the
/// loop benchmark's, finds it installed).
static STOP_SIGNAL: AtomicBool = AtomicBool::new(false);

pub(super) fn install_signals() -> Result<(), DaemonError> {
    STOP_SIGNAL.store(false, Ordering::Release);
    match ctrlc::set_handler(|| STOP_SIGNAL.store(true, Ordering::Release)) {
        Ok(()) | Err(ctrlc::Error::MultipleHandlers) => {}
        Err(e) => return Err(DaemonError::Signals(e.to_string())),
    }
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    let rc = unsafe { libc::signal(libc::SIGUSR1, on_sigusr1 as *const () as libc::sighandler_t) };
    if rc == libc::SIG_ERR {
        return Err(DaemonError::Signals("SIGUSR1 handler".into()));
    }
    Ok(())
}

pub(super) fn report_realtime(status: &RealtimeStatus, rate_hz: f64) {
    if status.is_realtime() {
        tracing::info!(
            "real time granted: SCHED_FIFO priority {}, memory locked, cpu {:?}",
            status.priority,
            status.cpu
        );
    } else {
        tracing::warn!(
            "NOT REAL TIME: the control loop at {rate_hz} Hz will run, but its deadlines are not protected"
        );
    }
    for p in &status.problems {
        tracing::warn!("real-time setup: {p}");
    }
}

/// The non-real-time supervisor: systemd READY / WATCHDOG / STOPPING, the duration, SIGUSR1
/// resets, the requests of `<service_name>/requests` (the gateway's ResetFault and
/// RequestStop). Returns when the loop has been told to stop.
pub(super) fn supervise(
    shared: &LoopShared,
    duration_s: Option<f64>,
    started: Instant,
    requests: Option<&lathe_telemetry::RequestReceiver>,
    chatter: &ChatterShared,
) {
    let watchdog = sd_notify::watchdog_enabled();
    let tick = watchdog.map_or(Duration::from_millis(100), |w| {
        (w / 4).clamp(Duration::from_millis(10), Duration::from_millis(100))
    });
    let mut ready_sent = false;
    let mut last_cycles = 0;
    let mut last_state = u32::MAX;
    loop {
        std::thread::sleep(tick);
        let cycles = shared.cycles.load(Ordering::Acquire);
        if !ready_sent && cycles > 0 {
            let _ = sd_notify::notify(&[sd_notify::NotifyState::Ready]);
            ready_sent = true;
        }
        // The watchdog is fed only while the control thread makes progress.
        if watchdog.is_some() && cycles > last_cycles {
            let _ = sd_notify::notify(&[sd_notify::NotifyState::Watchdog]);
        }
        last_cycles = cycles;
        let state = shared.state.load(Ordering::Acquire);
        if state != last_state {
            let code = shared.fault_code.load(Ordering::Acquire);
            let text = format!(
                "state {:?}, fault code {code} ({})",
                ControllerState::from_u32(state),
                if code == 0 {
                    "none"
                } else {
                    lathe_control::fault_code_reason(code)
                }
            );
            let _ = sd_notify::notify(&[sd_notify::NotifyState::Status(&text)]);
            last_state = state;
        }
        if STOP_SIGNAL.swap(false, Ordering::AcqRel) {
            shared.stop.store(true, Ordering::Release);
        }
        if RESET_SIGNAL.swap(false, Ordering::AcqRel) {
            shared.reset_request.store(true, Ordering::Release);
        }
        if let Some(requests) = requests {
            poll_requests(shared, requests, chatter);
        }
        if duration_s.is_some_and(|d| started.elapsed().as_secs_f64() >= d) {
            shared.stop.store(true, Ordering::Release);
        }
        if shared.stop.load(Ordering::Acquire) {
            let _ = sd_notify::notify(&[sd_notify::NotifyState::Stopping]);
            return;
        }
    }
}

/// Applies every waiting request: ResetFault as SIGUSR1 (`reset_request`), RequestStop as
/// SIGTERM (`stop`), SetSpindleSpeed to the chatter detector; each logged with the user who
/// asked.
fn poll_requests(
    shared: &LoopShared,
    requests: &lathe_telemetry::RequestReceiver,
    chatter: &ChatterShared,
) {
    use lathe_telemetry::RequestKind;
    loop {
        let request = match requests.try_receive() {
            Ok(Some(r)) => r,
            Ok(None) => return,
            Err(e) => {
                tracing::warn!("control requests: {}", crate::report::error_chain(&e));
                return;
            }
        };
        let user = request.user_name();
        match RequestKind::from_u32(request.kind) {
            Some(RequestKind::ResetFault) => {
                tracing::info!(
                    "fault reset requested by {user:?} (request {})",
                    request.sequence
                );
                shared.reset_request.store(true, Ordering::Release);
            }
            Some(RequestKind::RequestStop) => {
                tracing::info!("stop requested by {user:?} (request {})", request.sequence);
                shared.stop.store(true, Ordering::Release);
            }
            Some(RequestKind::SetSpindleSpeed)
                if request.value.is_finite() && request.value >= 0.0 =>
            {
                tracing::info!(
                    "spindle speed {} rev/min from {user:?} (request {})",
                    request.value,
                    request.sequence
                );
                chatter.request_speed_rpm(request.value);
            }
            Some(RequestKind::SetSpindleSpeed) => tracing::warn!(
                "spindle speed {} rev/min from {user:?} ignored: expected a finite speed >= 0",
                request.value
            ),
            None => tracing::warn!(
                "control request of unknown kind {} from {user:?} ignored",
                request.kind
            ),
        }
    }
}

pub(super) fn stop_logger(stop: &AtomicBool, handle: std::thread::JoinHandle<()>) {
    stop.store(true, Ordering::Release);
    let _ = handle.join();
}

#[cfg(test)]
mod tests {
    use super::*;
    use lathe_hal::{Command, ErrorKind, Reading, RtError};
    use lathe_telemetry::{RequestKind, RequestReceiver, RequestSender};
    use std::sync::Mutex;

    /// The lifecycle calls a [`Recording`] saw, each with the name of the thread that made it.
    type Calls = Arc<Mutex<Vec<(&'static str, String)>>>;

    /// The embedded default's configured sim backend, recording each lifecycle call with the
    /// name of the thread that made it; `refuse`: its activation fails.
    struct Recording {
        inner: Box<dyn Hal + Send>,
        calls: Calls,
        refuse: bool,
    }

    impl Recording {
        fn note(&self, call: &'static str) {
            let thread = std::thread::current().name().unwrap_or("").to_string();
            let mut calls = self.calls.lock().unwrap_or_else(|e| e.into_inner());
            if calls.last().is_none_or(|(last, _)| *last != call) {
                calls.push((call, thread));
            }
        }
    }

    impl Hal for Recording {
        fn name(&self) -> &'static str {
            "recording"
        }
        fn configure(&mut self) -> Result<(), SetupError> {
            self.note("configure");
            self.inner.configure()
        }
        fn activate(&mut self) -> Result<(), SetupError> {
            self.note("activate");
            if self.refuse {
                return Err(SetupError::new(
                    ErrorKind::Io,
                    "no heartbeat from the probe",
                ));
            }
            self.inner.activate()
        }
        fn read(&mut self, out: &mut Reading) -> Result<(), RtError> {
            self.note("read");
            self.inner.read(out)
        }
        fn write(&mut self, command: &Command) -> Result<(), RtError> {
            self.inner.write(command)
        }
        fn safe_stop(&mut self) -> Result<(), RtError> {
            self.note("safe_stop");
            self.inner.safe_stop()
        }
        fn deactivate(&mut self) -> Result<(), SetupError> {
            self.note("deactivate");
            self.inner.deactivate()
        }
    }

    /// The control thread over [`Recording`], set up (without real time), waiting for its word.
    fn recorded_thread(refuse: bool) -> (ControlThread, Arc<LoopShared>, Calls) {
        let loaded = crate::config::embedded_default().unwrap_or_else(|e| panic!("{e}"));
        let options = super::super::RunOptions::default();
        let calls = Arc::new(Mutex::new(Vec::new()));
        let hal = Recording {
            inner: super::super::build_hal(&loaded, &options).unwrap_or_else(|e| panic!("{e}")),
            calls: Arc::clone(&calls),
            refuse,
        };
        let prepared =
            super::super::prepare_with(&loaded, Box::new(hal)).unwrap_or_else(|e| panic!("{e}"));
        let (log, _) = lathe_control::log_ring::spawn_logger(64, Arc::new(AtomicBool::new(false)))
            .unwrap_or_else(|e| panic!("{e}"));
        let shared = Arc::new(LoopShared::default());
        let telemetry: Box<dyn TelemetrySink + Send> = Box::new(lathe_control::NoTelemetry);
        let control_loop = daemon_loop(prepared, telemetry, log, &shared, false);
        let rt = RealtimeConfig {
            priority: 0,
            cpu: None,
            lock_memory: false,
            require_realtime: false,
        };
        let thread = spawn_control_thread(control_loop, rt).unwrap_or_else(|e| panic!("{e}"));
        (thread, shared, calls)
    }

    fn calls_of(calls: &Mutex<Vec<(&'static str, String)>>) -> Vec<(&'static str, String)> {
        calls.lock().unwrap_or_else(|e| e.into_inner()).clone()
    }

    fn assert_ended_without_running(thread: ControlThread) {
        let ended = thread.handle.join().unwrap_or_else(|_| panic!("joined"));
        assert!(ended.is_none(), "the loop ran");
    }

    fn on_rt(call: &'static str) -> (&'static str, String) {
        (call, "lathe-avc-rt".to_string())
    }

    /// The devices start on the control thread, after its real-time set-up and only when the
    /// loop will run: a daemon that refuses (no real time) never starts them.
    #[test]
    fn the_backend_is_activated_on_the_control_thread_only_for_a_loop_that_runs() {
        let (thread, _, calls) = recorded_thread(false);
        let configured = calls_of(&calls);
        assert_eq!(
            configured.len(),
            1,
            "only configured before the word: {configured:?}"
        );
        assert_eq!(configured[0].0, "configure");
        // Real time required and not had (the thread asked for none).
        let refused = thread.start(true, "recording");
        assert!(
            matches!(refused, Err(DaemonError::RealtimeRefused(_))),
            "{refused:?}"
        );
        assert_ended_without_running(thread);
        assert_eq!(
            calls_of(&calls)[1..],
            [on_rt("safe_stop"), on_rt("deactivate")],
            "refused: stopped safely, never activated"
        );

        let (thread, shared, calls) = recorded_thread(false);
        let started = thread.start(false, "recording");
        assert!(started.is_ok(), "{started:?}");
        wait_for("the loop's first read", || calls_of(&calls).len() >= 3);
        shared.stop.store(true, Ordering::Release);
        let (_, stats) = thread
            .handle
            .join()
            .unwrap_or_else(|_| panic!("joined"))
            .unwrap_or_else(|| panic!("ran"));
        assert!(stats.cycles > 0);
        assert_eq!(calls_of(&calls)[1..3], [on_rt("activate"), on_rt("read")]);
    }

    /// A backend that will not activate is reported to the daemon, and the loop never reads it.
    #[test]
    fn a_failed_activation_is_reported_and_the_loop_never_runs() {
        let (thread, _, calls) = recorded_thread(true);
        let e = thread.start(false, "recording").expect_err("refused");
        assert!(
            matches!(
                e,
                DaemonError::Hal {
                    stage: "activate",
                    ..
                }
            ),
            "{e:?}"
        );
        assert!(e.to_string().contains("no heartbeat from the probe"), "{e}");
        assert_ended_without_running(thread);
        assert_eq!(
            calls_of(&calls)[1..],
            [on_rt("activate"), on_rt("safe_stop"), on_rt("deactivate")]
        );
    }

    fn wait_for(what: &str, mut done: impl FnMut() -> bool) {
        let until = Instant::now() + Duration::from_secs(5);
        while !done() {
            assert!(Instant::now() < until, "timed out waiting for {what}");
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// A ResetFault request sets `reset_request` (as SIGUSR1), a RequestStop sets `stop` (as
    /// SIGTERM) and the supervisor returns.
    #[test]
    fn requests_reset_the_fault_set_the_speed_and_stop_the_loop() {
        let service = format!("lathe-avc-test/requests-{}", std::process::id());
        let shared = Arc::new(LoopShared::default());
        let chatter = Arc::new(ChatterShared::new(2200.0));
        let (s, c) = (Arc::clone(&shared), Arc::clone(&chatter));
        let name = service.clone();
        let supervisor = std::thread::spawn(move || {
            let receiver = RequestReceiver::open(&name, "lathe-avc-test-daemon").unwrap();
            supervise(&s, None, Instant::now(), Some(&receiver), &c);
        });
        let mut sender = RequestSender::open(&service, "lathe-avc-test-gateway").unwrap();
        wait_for("the daemon's subscriber", || sender.subscribers() > 0);
        assert_eq!(sender.send(RequestKind::ResetFault, "alice").unwrap(), 1);
        wait_for("the reset request", || {
            shared.reset_request.load(Ordering::Acquire)
        });
        sender
            .send_value(RequestKind::SetSpindleSpeed, 2310.0, "cnc")
            .unwrap();
        wait_for("the speed", || chatter.speed_rpm() == 2310.0);
        assert_eq!(chatter.take_speed_request_rpm(), Some(2310.0));
        assert!(!shared.stop.load(Ordering::Acquire));
        sender.send(RequestKind::RequestStop, "alice").unwrap();
        wait_for("the stop", || supervisor.is_finished());
        assert!(shared.stop.load(Ordering::Acquire));
        supervisor.join().unwrap();
    }
}

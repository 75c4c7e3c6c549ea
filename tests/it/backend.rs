//! Issue #23, item 1: a backend plugs in through the backend room alone. This test's backend
//! (its own `Hal`, wrapping the simulated lathe's truth plant, counting the commands written)
//! is registered from outside the crate, selected by `hal.backend`, and runs `check`, `design`,
//! `run --duration` and `commission` without any other app file knowing it.

use crate::common;

use lathe_avc::commission::{CommissionOptions, commission};
use lathe_avc::config::backend::{
    self, ActuationDelay, Backend, BackendError, BuildRequest, register,
};
use lathe_avc::config::{Config, LoadedConfig};
use lathe_avc::realtime::RunOptions;
use lathe_hal::sim::SimHal;
use lathe_hal::{Command, Hal, Reading, RtError, SetupError};
use std::sync::Once;
use std::sync::atomic::{AtomicU64, Ordering};

/// The commands every [`Wrapped`] wrote, to show they went through this test's `Hal`.
static WRITES: AtomicU64 = AtomicU64::new(0);

/// The test's `Hal`: the simulated lathe behind a layer of its own.
struct Wrapped(SimHal);

impl Hal for Wrapped {
    fn name(&self) -> &'static str {
        "wrapped-sim"
    }
    fn configure(&mut self) -> Result<(), SetupError> {
        self.0.configure()
    }
    fn activate(&mut self) -> Result<(), SetupError> {
        self.0.activate()
    }
    fn read(&mut self, out: &mut Reading) -> Result<(), RtError> {
        self.0.read(out)
    }
    fn write(&mut self, command: &Command) -> Result<(), RtError> {
        WRITES.fetch_add(1, Ordering::Relaxed);
        self.0.write(command)
    }
    fn safe_stop(&mut self) -> Result<(), RtError> {
        self.0.safe_stop()
    }
    fn deactivate(&mut self) -> Result<(), SetupError> {
        self.0.deactivate()
    }
}

/// The test's backend: `hal.backend = "test-wrapped-sim"`.
struct TestBackend;

const NAME: &str = "test-wrapped-sim";
const DELAY_S: f64 = 25e-6;

impl Backend for TestBackend {
    fn name(&self) -> &'static str {
        NAME
    }
    fn describe(&self, _config: &Config) -> String {
        "the test's wrapped simulated lathe".into()
    }
    fn default_delay(&self, _config: &Config) -> ActuationDelay {
        ActuationDelay {
            delay_s: DELAY_S,
            source: "the test backend's default".into(),
        }
    }
    fn simulated(&self) -> bool {
        true
    }
    fn build(
        &self,
        config: &Config,
        request: &BuildRequest<'_>,
    ) -> Result<Box<dyn Hal + Send>, BackendError> {
        let spec = request.truth_plant(config)?;
        Ok(Box::new(Wrapped(SimHal::new(
            spec,
            request.sim_faults.to_vec(),
        ))))
    }
}

static TEST_BACKEND: TestBackend = TestBackend;

fn registered() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| register(&TEST_BACKEND).unwrap_or_else(|e| panic!("{e}")));
}

/// configs/sim.toml on the test backend, without telemetry and the missed-deadline fault (a
/// loaded test host misses deadlines).
fn on_test_backend() -> LoadedConfig {
    registered();
    let text = common::sim_text_with(&[("missed_deadline_streak", "1000000")])
        .replacen("backend = \"sim\"", &format!("backend = \"{NAME}\""), 1)
        .replacen(
            "[telemetry]\nenabled = true",
            "[telemetry]\nenabled = false",
            1,
        );
    common::load_text(&text)
}

#[test]
fn a_registered_backend_checks_designs_runs_and_commissions() {
    let loaded = on_test_backend();
    assert_eq!(backend::of(&loaded.config).name(), NAME);

    let checked = lathe_avc::commands::check::run(&loaded).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        checked.contains("backend: the test's wrapped simulated lathe"),
        "{checked}"
    );
    assert!(checked.contains("the test backend's default"), "{checked}");

    let assessed = lathe_avc::commands::design::assess(&loaded).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(assessed.design.delay.delay_s, DELAY_S);

    let before = WRITES.load(Ordering::Relaxed);
    let options = RunOptions {
        duration_s: Some(0.2),
        ..RunOptions::default()
    };
    let summary =
        lathe_avc::realtime::daemon::run(&loaded, &options).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(summary.backend, "wrapped-sim");
    assert!(summary.cycles > 0, "{summary:?}");
    assert!(WRITES.load(Ordering::Relaxed) > before);

    let before = WRITES.load(Ordering::Relaxed);
    let done = commission(&loaded, &CommissionOptions::default(), &mut |_, _| {})
        .unwrap_or_else(|e| panic!("commission: {e}"));
    assert_eq!(done.backend, NAME);
    assert_eq!(done.axes.len(), 2);
    assert!(WRITES.load(Ordering::Relaxed) > before);
}

#[test]
fn a_backend_name_is_registered_once_and_an_unknown_one_is_refused() {
    registered();
    assert!(matches!(
        register(&TEST_BACKEND),
        Err(BackendError::Taken(NAME))
    ));
    assert!(backend::names().contains(&"sim") && backend::names().contains(&NAME));
    let text = common::sim_text_with(&[]).replacen("backend = \"sim\"", "backend = \"nope\"", 1);
    let err = lathe_avc::config::load_str(&text, "variant.toml", std::path::Path::new("configs"))
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(
        err.contains("hal.backend") && err.contains("unknown backend \"nope\""),
        "{err}"
    );
}

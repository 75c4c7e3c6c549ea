//! The process's log output: `tracing` events formatted to stderr, or, while a full-screen view
//! owns the terminal (the `monitor` scope), to that view as lines. Never on the real-time
//! path: the control thread logs through its lock-free ring to the logger thread.

use std::io::Write;
use std::sync::Mutex;

/// Takes one log line; false when it could not (the line then goes to stderr).
pub type LineSink = Box<dyn Fn(String) -> bool + Send>;

/// Where log lines go while redirected.
static REDIRECT: Mutex<Option<LineSink>> = Mutex::new(None);

/// Sets up `tracing`: events filtered by `RUST_LOG` (default `info`), without targets, with
/// ANSI colour when `colour`, written through [`LogWriter`].
pub fn init(colour: bool) {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(LogWriter::default)
        .with_ansi(colour)
        .with_target(false)
        .try_init();
}

/// Gives every log line to `sink` instead of stderr until the guard is dropped.
pub fn redirect(sink: LineSink) -> Redirect {
    *lock() = Some(sink);
    Redirect(())
}

/// While alive, log lines go to the sink given to [`redirect`].
#[must_use = "the redirection ends when the guard is dropped"]
pub struct Redirect(());

impl Drop for Redirect {
    fn drop(&mut self) {
        *lock() = None;
    }
}

fn lock() -> std::sync::MutexGuard<'static, Option<LineSink>> {
    // A thread that panicked while holding it left a valid Option behind.
    REDIRECT
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// One event's formatted text, sent on drop (the fmt layer makes one writer per event).
#[derive(Default)]
pub struct LogWriter {
    buffer: Vec<u8>,
}

impl Write for LogWriter {
    fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
        self.buffer.extend_from_slice(bytes);
        Ok(bytes.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Drop for LogWriter {
    fn drop(&mut self) {
        if self.buffer.is_empty() {
            return;
        }
        let text = String::from_utf8_lossy(&self.buffer);
        let sent = match lock().as_ref() {
            Some(sink) => text.lines().all(|line| sink(line.to_string())),
            None => false,
        };
        if !sent {
            let _ = std::io::stderr().write_all(&self.buffer);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_go_to_the_redirect_while_it_lasts_then_back_to_stderr() {
        let (tx, rx) = std::sync::mpsc::channel();
        {
            let _guard = redirect(Box::new(move |line| tx.send(line).is_ok()));
            let mut w = LogWriter::default();
            let _ = w.write_all(b"first line\nsecond");
            drop(w);
            assert_eq!(rx.try_recv().ok().as_deref(), Some("first line"));
            assert_eq!(rx.try_recv().ok().as_deref(), Some("second"));
        }
        let mut w = LogWriter::default();
        let _ = w.write_all(b"to stderr\n");
        drop(w);
        assert!(rx.try_recv().is_err(), "a line went to the ended redirect");
    }
}

//! The scope's terminal: its keys, read without crossterm's event reader, and how to tell that
//! the terminal is gone.

use std::io::IsTerminal;
use std::time::Duration;

/// A key of the scope.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Key {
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
pub(super) enum Input {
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
pub(super) struct Keyboard {
    fd: libc::c_int,
    /// /dev/tty when stdin is not a terminal (closed on drop).
    _tty: Option<std::fs::File>,
}

impl Keyboard {
    /// The terminal to read keys from, or `None` when there is none.
    pub(super) fn open() -> Option<Self> {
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
    pub(super) fn wait(&mut self, timeout: Duration) -> Input {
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
pub(super) fn terminal_gone(e: &std::io::Error) -> bool {
    e.raw_os_error() == Some(libc::EIO)
        || matches!(
            e.kind(),
            std::io::ErrorKind::BrokenPipe | std::io::ErrorKind::UnexpectedEof
        )
}

/// Removes ANSI escape sequences (`ESC [ ... letter`).
pub(super) fn strip_ansi(line: &str) -> String {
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

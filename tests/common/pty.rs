//! A pseudo-terminal for tests that need a child on a terminal (the monitor's scope, coloured
//! logs): the child gets the slave side, the test reads the master side on a thread (a child
//! writing to a full terminal would block), and can hang the terminal up by closing the master.
#![allow(dead_code)]

use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::process::{Child, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// A pseudo-terminal pair and a thread copying what the child writes.
pub struct Pty {
    master: Option<OwnedFd>,
    slave: Option<OwnedFd>,
    output: Arc<Mutex<Vec<u8>>>,
    stop: Arc<AtomicBool>,
    reader: Option<JoinHandle<()>>,
}

fn check(rc: libc::c_int, what: &str) {
    assert!(rc >= 0, "{what}: {}", std::io::Error::last_os_error());
}

impl Pty {
    /// Opens a pair with a `cols` x `rows` window (neither side becomes anyone's controlling
    /// terminal) and starts reading the master.
    pub fn open(cols: u16, rows: u16) -> Self {
        // SAFETY: plain libc calls on descriptors owned here; ptsname_r writes into `name`.
        let (master, slave) = unsafe {
            let m = libc::posix_openpt(libc::O_RDWR | libc::O_NOCTTY | libc::O_CLOEXEC);
            check(m, "posix_openpt");
            check(libc::grantpt(m), "grantpt");
            check(libc::unlockpt(m), "unlockpt");
            let mut name = [0 as libc::c_char; 128];
            check(
                libc::ptsname_r(m, name.as_mut_ptr(), name.len()),
                "ptsname_r",
            );
            let s = libc::open(
                name.as_ptr(),
                libc::O_RDWR | libc::O_NOCTTY | libc::O_CLOEXEC,
            );
            check(s, "open the pty slave");
            let size = libc::winsize {
                ws_row: rows,
                ws_col: cols,
                ws_xpixel: 0,
                ws_ypixel: 0,
            };
            check(libc::ioctl(s, libc::TIOCSWINSZ, &size), "TIOCSWINSZ");
            (OwnedFd::from_raw_fd(m), OwnedFd::from_raw_fd(s))
        };
        let output = Arc::new(Mutex::new(Vec::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let reader_fd = master.try_clone().expect("dup the pty master");
        let reader = {
            let (output, stop) = (Arc::clone(&output), Arc::clone(&stop));
            std::thread::spawn(move || read_master(&reader_fd, &output, &stop))
        };
        Self {
            master: Some(master),
            slave: Some(slave),
            output,
            stop,
            reader: Some(reader),
        }
    }

    /// A copy of the slave side for a child's stdin, stdout or stderr.
    pub fn slave_stdio(&self) -> Stdio {
        let slave = self.slave.as_ref().expect("slave open");
        Stdio::from(slave.try_clone().expect("dup the pty slave"))
    }

    /// Closes this process's copy of the slave (after the child was spawned), so that the
    /// child holds the only one.
    pub fn close_slave(&mut self) {
        self.slave = None;
    }

    /// Everything the child wrote so far.
    pub fn output(&self) -> String {
        let bytes = self.output.lock().unwrap_or_else(|p| p.into_inner());
        String::from_utf8_lossy(&bytes).into_owned()
    }

    /// Hangs the terminal up: stops the reader and closes the master (and the slave copy), so
    /// the child's terminal reads end-of-file from now on.
    pub fn hang_up(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(r) = self.reader.take() {
            let _ = r.join();
        }
        self.slave = None;
        self.master = None;
    }
}

impl Drop for Pty {
    fn drop(&mut self) {
        self.hang_up();
    }
}

fn read_master(fd: &OwnedFd, output: &Mutex<Vec<u8>>, stop: &AtomicBool) {
    let mut buf = [0u8; 4096];
    while !stop.load(Ordering::Acquire) {
        let mut pfd = libc::pollfd {
            fd: fd.as_raw_fd(),
            events: libc::POLLIN,
            revents: 0,
        };
        // SAFETY: one valid pollfd.
        let ready = unsafe { libc::poll(&mut pfd, 1, 20) };
        if ready <= 0 || pfd.revents & libc::POLLIN == 0 {
            if pfd.revents & (libc::POLLHUP | libc::POLLERR) != 0 {
                // No slave open yet or any more: wait for the stop flag.
                std::thread::sleep(Duration::from_millis(20));
            }
            continue;
        }
        // SAFETY: reads into a buffer of the given length.
        let n = unsafe { libc::read(fd.as_raw_fd(), buf.as_mut_ptr().cast(), buf.len()) };
        if n > 0 {
            let mut out = output.lock().unwrap_or_else(|p| p.into_inner());
            out.extend_from_slice(&buf[..n as usize]);
        } else {
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

/// How a child ended: its exit code (None when killed by a signal or by the timeout) and the
/// CPU time it used, s.
#[derive(Debug, Clone, Copy)]
pub struct Ended {
    /// Whether it exited before the timeout.
    pub in_time: bool,
    /// Exit code, when it exited normally.
    pub code: Option<i32>,
    /// User + system CPU time, s.
    pub cpu_s: f64,
    /// Wall time until it ended (or until the timeout), s.
    pub wall_s: f64,
}

/// Waits up to `timeout` for `child`, reaping it with wait4 to get its CPU time; on timeout
/// reads its CPU time from /proc, kills it and reports `in_time: false`. Do not wait for the
/// child again afterwards.
pub fn wait_with_cpu(child: &mut Child, timeout: Duration) -> Ended {
    let pid = child.id() as libc::pid_t;
    let start = Instant::now();
    loop {
        let mut status = 0;
        // SAFETY: zeroed rusage is a valid out-parameter.
        let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
        // SAFETY: wait4 on our own child's pid.
        let rc = unsafe { libc::wait4(pid, &mut status, libc::WNOHANG, &mut usage) };
        if rc == pid {
            let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
            return Ended {
                in_time: true,
                code: libc::WIFEXITED(status).then(|| libc::WEXITSTATUS(status)),
                cpu_s: tv(usage.ru_utime) + tv(usage.ru_stime),
                wall_s: start.elapsed().as_secs_f64(),
            };
        }
        if start.elapsed() > timeout {
            let cpu_s = proc_cpu_s(pid);
            let _ = child.kill();
            let _ = child.wait();
            return Ended {
                in_time: false,
                code: None,
                cpu_s,
                wall_s: start.elapsed().as_secs_f64(),
            };
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// utime + stime of a live process from /proc/PID/stat, s (0 when unreadable).
pub fn proc_cpu_s(pid: libc::pid_t) -> f64 {
    let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
        return 0.0;
    };
    // Fields after the parenthesized command name; utime and stime are fields 14 and 15.
    let after = stat.rsplit_once(')').map_or("", |(_, rest)| rest);
    let fields: Vec<&str> = after.split_whitespace().collect();
    let ticks = |i: usize| {
        fields
            .get(i)
            .and_then(|f| f.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
    (ticks(11) + ticks(12)) / hz
}

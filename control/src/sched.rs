//! Real-time setup of the control thread: memory locking, a prefaulted stack, SCHED_FIFO and
//! CPU affinity. Each step reports what was granted; nothing here panics.

use serde::Serialize;

/// What the operating system granted.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct RealtimeStatus {
    /// mlockall(MCL_CURRENT | MCL_FUTURE) succeeded.
    pub memory_locked: bool,
    /// The control thread runs under SCHED_FIFO.
    pub fifo: bool,
    /// Its FIFO priority (0 when not FIFO).
    pub priority: i32,
    /// The CPU it is pinned to, when pinned.
    pub cpu: Option<usize>,
    /// The CPU `realtime.cpu` asked for (none: no pinning asked).
    pub cpu_requested: Option<usize>,
    /// The kernel is PREEMPT_RT (/sys/kernel/realtime reads 1).
    pub rt_kernel: bool,
    /// Why something was not granted, one line each.
    pub problems: Vec<String>,
}

impl RealtimeStatus {
    /// FIFO, locked memory and, when `realtime.cpu` asks for one, the pinning: what the daemon
    /// needs to hold its deadlines.
    pub fn is_realtime(&self) -> bool {
        self.missing().is_empty()
    }

    /// What was asked for and not granted, one line each (empty when real time).
    pub fn missing(&self) -> Vec<String> {
        let mut missing = Vec::new();
        if !self.fifo {
            missing.push("SCHED_FIFO was not granted".to_string());
        }
        if !self.memory_locked {
            missing.push("memory is not locked".to_string());
        }
        if let Some(cpu) = self.cpu_requested
            && self.cpu != Some(cpu)
        {
            missing.push(format!(
                "the control thread is not pinned to CPU {cpu} (realtime.cpu)"
            ));
        }
        if !missing.is_empty() && !self.problems.is_empty() {
            let why = self
                .problems
                .iter()
                .filter(|p| !p.contains("PREEMPT_RT"))
                .cloned()
                .collect::<Vec<_>>()
                .join("; ");
            if !why.is_empty() {
                missing.push(format!("because: {why}"));
            }
        }
        missing
    }
}

/// Locks all current and future pages of the process in RAM (no page faults in the loop).
pub fn lock_memory() -> Result<(), String> {
    // SAFETY: plain system call with flag arguments.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if rc == 0 {
        Ok(())
    } else {
        Err(format!(
            "mlockall failed: {} (raise LimitMEMLOCK / ulimit -l)",
            std::io::Error::last_os_error()
        ))
    }
}

/// Touches `bytes` of stack so that its pages are mapped (and locked) before the loop.
#[inline(never)]
pub fn prefault_stack(bytes: usize) {
    const CHUNK: usize = 16 * 1024;
    let buf = [0u8; CHUNK];
    std::hint::black_box(&buf);
    if bytes > CHUNK {
        prefault_stack(bytes - CHUNK);
    }
}

/// Puts the calling thread under SCHED_FIFO at `priority`, its children (a `fork`, a
/// spawned command) back under SCHED_OTHER (`SCHED_RESET_ON_FORK`): a helper it starts must not
/// take the CPU from the real-time threads while it runs (a `tc` that inherited priority 90 in
/// the CAN VM test held a CPU for hundreds of cycles, starving its network softirq and
/// delivering the daemon's frames out of order).
pub fn set_fifo(priority: i32) -> Result<(), String> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    let policy = libc::SCHED_FIFO | libc::SCHED_RESET_ON_FORK;
    // SAFETY: pthread_self is always valid; param is a valid struct.
    let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), policy, &param) };
    if rc == 0 {
        Ok(())
    } else {
        Err(format!(
            "SCHED_FIFO priority {priority} refused: {} (needs CAP_SYS_NICE or LimitRTPRIO >= {priority})",
            std::io::Error::from_raw_os_error(rc)
        ))
    }
}

/// The CPUs this process may run on (its affinity mask), ascending; empty when unknown.
pub fn allowed_cpus() -> Vec<usize> {
    // SAFETY: cpu_set_t is plain data; sched_getaffinity fills it; CPU_ISSET reads it.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Vec::new();
        }
        (0..8 * std::mem::size_of::<libc::cpu_set_t>())
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect()
    }
}

/// `0-1, 4` style list of CPUs.
fn cpu_list(cpus: &[usize]) -> String {
    let mut groups: Vec<String> = Vec::new();
    let mut i = 0;
    while i < cpus.len() {
        let mut j = i;
        while j + 1 < cpus.len() && cpus[j + 1] == cpus[j] + 1 {
            j += 1;
        }
        groups.push(if i == j {
            cpus[i].to_string()
        } else {
            format!("{}-{}", cpus[i], cpus[j])
        });
        i = j + 1;
    }
    groups.join(", ")
}

/// Pins the calling thread to `cpu`.
pub fn pin_to_cpu(cpu: usize) -> Result<(), String> {
    let allowed = allowed_cpus();
    if !allowed.is_empty() && !allowed.contains(&cpu) {
        return Err(format!(
            "pinning to CPU {cpu} failed: this process may run only on CPU(s) {} (a CPU that does not exist, is offline or outside the cpuset)",
            cpu_list(&allowed)
        ));
    }
    // SAFETY: cpu_set_t is plain data; CPU_SET bounds-checks against its size.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if cpu >= 8 * std::mem::size_of::<libc::cpu_set_t>() {
            return Err(format!("CPU {cpu} is out of range"));
        }
        libc::CPU_SET(cpu, &mut set);
        let rc = libc::pthread_setaffinity_np(
            libc::pthread_self(),
            std::mem::size_of::<libc::cpu_set_t>(),
            &set,
        );
        if rc == 0 {
            Ok(())
        } else {
            Err(format!(
                "pinning to CPU {cpu} failed: {}",
                std::io::Error::from_raw_os_error(rc)
            ))
        }
    }
}

/// Whether the running kernel is PREEMPT_RT (the file exists and reads 1 on RT kernels; uname
/// parsing is unreliable since 6.12).
pub fn rt_kernel() -> bool {
    std::fs::read_to_string("/sys/kernel/realtime")
        .map(|s| s.trim() == "1")
        .unwrap_or(false)
}

/// Applies the whole setup to the calling thread and says what was granted.
pub fn setup_current_thread(priority: i32, cpu: Option<usize>, lock: bool) -> RealtimeStatus {
    let mut status = RealtimeStatus {
        rt_kernel: rt_kernel(),
        cpu_requested: cpu,
        ..RealtimeStatus::default()
    };
    if lock {
        match lock_memory() {
            Ok(()) => status.memory_locked = true,
            Err(e) => status.problems.push(e),
        }
    } else {
        status
            .problems
            .push("memory locking disabled by realtime.lock_memory = false".into());
    }
    prefault_stack(256 * 1024);
    if let Some(cpu) = cpu {
        match pin_to_cpu(cpu) {
            Ok(()) => status.cpu = Some(cpu),
            Err(e) => status.problems.push(e),
        }
    }
    match set_fifo(priority) {
        Ok(()) => {
            status.fifo = true;
            status.priority = priority;
        }
        Err(e) => status.problems.push(e),
    }
    if !status.rt_kernel {
        status.problems.push(
            "the kernel is not PREEMPT_RT: expect wake latencies of tens of us and occasional ms"
                .into(),
        );
    }
    status
}

#[cfg(test)]
mod tests {
    use super::*;

    fn granted() -> RealtimeStatus {
        RealtimeStatus {
            memory_locked: true,
            fifo: true,
            priority: 80,
            ..RealtimeStatus::default()
        }
    }

    #[test]
    fn a_requested_cpu_that_was_not_granted_is_not_real_time() {
        assert!(granted().is_realtime());
        let pinned = RealtimeStatus {
            cpu: Some(1),
            cpu_requested: Some(1),
            ..granted()
        };
        assert!(pinned.is_realtime());
        let unpinned = RealtimeStatus {
            cpu_requested: Some(64),
            problems: vec!["pinning to CPU 64 failed: no such CPU".into()],
            ..granted()
        };
        assert!(!unpinned.is_realtime());
        let missing = unpinned.missing().join("; ");
        assert!(
            missing.contains("CPU 64") && missing.contains("no such CPU"),
            "{missing}"
        );
    }

    #[test]
    fn pinning_to_a_cpu_outside_the_affinity_mask_names_the_allowed_ones() {
        let allowed = allowed_cpus();
        assert!(!allowed.is_empty());
        let absent = allowed.last().copied().unwrap_or(0) + 1000;
        let e = pin_to_cpu(absent).unwrap_err();
        assert!(
            e.contains(&format!("CPU {absent}")) && e.contains("may run only on"),
            "{e}"
        );
        assert_eq!(cpu_list(&[0, 1, 2, 5, 7, 8]), "0-2, 5, 7-8");
    }

    /// Field 41 of a `/proc/.../stat` text: the scheduling policy (0 SCHED_OTHER, 1 SCHED_FIFO).
    fn policy_of(stat: &str) -> Option<u32> {
        let rest = &stat[stat.rfind(')')? + 1..];
        rest.split_whitespace().nth(41 - 3)?.parse().ok()
    }

    #[test]
    fn a_real_time_threads_children_run_under_sched_other() {
        let child_policy = std::thread::spawn(|| {
            if let Err(e) = set_fifo(10) {
                // Without CAP_SYS_NICE (or an RLIMIT_RTPRIO) there is no real-time thread.
                assert!(e.contains("not permitted"), "{e}");
                eprintln!("SCHED_FIFO not granted here ({e}): nothing to check");
                return None;
            }
            let own = std::fs::read_to_string("/proc/thread-self/stat").unwrap_or_default();
            assert_eq!(policy_of(&own), Some(1), "{own}");
            let out = std::process::Command::new("cat")
                .arg("/proc/self/stat")
                .output()
                .unwrap_or_else(|e| panic!("cat: {e}"));
            policy_of(&String::from_utf8_lossy(&out.stdout))
        })
        .join()
        .unwrap_or_else(|_| panic!("the real-time thread panicked"));
        if let Some(policy) = child_policy {
            assert_eq!(policy, 0, "the child inherited SCHED_FIFO");
        }
    }
}

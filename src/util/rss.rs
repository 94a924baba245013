//! The process's memory as the system counts it: peak and current resident set (RSS), the
//! figures `/usr/bin/time -v` reports as "Maximum resident set size"; and the CPU time it has
//! used, which benchmarks report beside wall time on a loaded machine.

/// The process's resource usage (`getrusage`), `None` where unknown.
fn usage() -> Option<libc::rusage> {
    #[cfg(unix)]
    {
        // SAFETY: getrusage only writes the struct it is given, which is zeroed and ours.
        let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
        // SAFETY: RUSAGE_SELF with a valid pointer to a rusage struct.
        if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) } == 0 {
            return Some(usage);
        }
    }
    None
}

/// Peak resident set of the process so far, in bytes; 0 where unknown.
pub fn peak() -> u64 {
    // Linux reports kibibytes.
    usage().map_or(0, |u| u64::try_from(u.ru_maxrss).unwrap_or(0) * 1024)
}

/// CPU time the process has used so far, user and system, on all its threads; zero where
/// unknown.
pub fn cpu_time() -> std::time::Duration {
    let seconds = |t: libc::timeval| {
        std::time::Duration::from_secs(u64::try_from(t.tv_sec).unwrap_or(0))
            + std::time::Duration::from_micros(u64::try_from(t.tv_usec).unwrap_or(0))
    };
    usage().map_or(std::time::Duration::ZERO, |u| seconds(u.ru_utime) + seconds(u.ru_stime))
}

/// Resident set of the process now, in bytes (`/proc/self/statm`); 0 where unknown.
pub fn current() -> u64 {
    let Ok(statm) = std::fs::read_to_string("/proc/self/statm") else { return 0 };
    let pages: u64 = statm.split_whitespace().nth(1).and_then(|p| p.parse().ok()).unwrap_or(0);
    // SAFETY: sysconf has no preconditions.
    let page = unsafe { libc::sysconf(libc::_SC_PAGESIZE) };
    pages * u64::try_from(page).unwrap_or(4096)
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_running_process_has_a_resident_set() {
        let block = vec![1u8; 8 << 20];
        assert!(super::peak() >= block.len() as u64);
        assert!(super::current() > 0);
        // 50 ms of wall time spinning on this thread uses some CPU time, however loaded the machine.
        let (before, start) = (super::cpu_time(), std::time::Instant::now());
        let mut x = 1u64;
        while start.elapsed() < std::time::Duration::from_millis(50) {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
        }
        assert!(super::cpu_time() > before, "{x}");
        assert_eq!(block.iter().map(|&b| u64::from(b)).sum::<u64>(), block.len() as u64);
    }
}

//! The process's memory as the system counts it: peak and current resident set (RSS), the
//! figures `/usr/bin/time -v` reports as "Maximum resident set size".

/// Peak resident set of the process so far, in bytes (`getrusage`); 0 where unknown.
pub fn peak() -> u64 {
    #[cfg(unix)]
    {
        // SAFETY: getrusage only writes the struct it is given, which is zeroed and ours.
        let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
        // SAFETY: RUSAGE_SELF with a valid pointer to a rusage struct.
        if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) } == 0 {
            // Linux reports kibibytes.
            return u64::try_from(usage.ru_maxrss).unwrap_or(0) * 1024;
        }
    }
    0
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
        assert_eq!(block.iter().map(|&b| u64::from(b)).sum::<u64>(), block.len() as u64);
    }
}

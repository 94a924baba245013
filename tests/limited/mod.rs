//! Running rt on hostile input without risk to the machine: the child's address space is limited
//! to 2 GiB (`setrlimit` between fork and exec) and it is killed after a time limit. Every hostile
//! input of tests/reliability.rs and tests/security.rs goes through [`rt_limited`], which fails
//! the test on a timeout and on the statuses of a crash (101 for a panic, 134 for an abort, a
//! death by signal).
#![allow(dead_code)]

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

pub const RT: &str = env!("CARGO_BIN_EXE_rt");

/// The address-space limit of a hostile run.
pub const ADDRESS_SPACE: u64 = 2 << 30;

/// Limits the address space of the command's process to `bytes`.
pub fn limit_address_space(command: &mut Command, bytes: u64) -> &mut Command {
    use std::os::unix::process::CommandExt;
    // SAFETY: the closure runs in the forked child before exec and only calls setrlimit, which is
    // async-signal-safe; it touches no memory of the parent.
    unsafe {
        command.pre_exec(move || {
            let limit = libc::rlimit { rlim_cur: bytes, rlim_max: bytes };
            if libc::setrlimit(libc::RLIMIT_AS, &limit) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        })
    }
}

/// Runs the command as the user `nobody` (uid and gid 65534) allowed `processes` processes and
/// threads in all, so that rt's threads past the first few cannot be started. Needs root.
pub fn limit_processes(command: &mut Command, processes: u64) -> &mut Command {
    use std::os::unix::process::CommandExt;
    // SAFETY: only setrlimit, setgid and setuid run between fork and exec; they are
    // async-signal-safe and touch no memory of the parent.
    unsafe {
        command.pre_exec(move || {
            let limit = libc::rlimit { rlim_cur: processes, rlim_max: processes };
            if libc::setrlimit(libc::RLIMIT_NPROC, &limit) != 0
                || libc::setgid(65534) != 0
                || libc::setuid(65534) != 0
            {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        })
    }
}

/// Runs `rt args` in `dir` under the memory limit, killed after `seconds`; panics on a timeout
/// or a crash, else returns what it printed.
pub fn rt_limited(dir: &Path, args: &[&str], seconds: u64) -> Output {
    rt_within(dir, args, seconds, ADDRESS_SPACE)
}

/// [`rt_limited`] with an address space of `bytes`.
pub fn rt_within(dir: &Path, args: &[&str], seconds: u64, bytes: u64) -> Output {
    let mut command = Command::new(RT);
    command.args(args).current_dir(dir);
    limit_address_space(&mut command, bytes);
    output_within(command, seconds)
}

/// Runs `command` (stdin closed, output captured), killed after `seconds`; panics on a timeout
/// or a crash, else returns what it printed.
pub fn output_within(mut command: Command, seconds: u64) -> Output {
    command.stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped());
    let mut child = command.spawn().unwrap();
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > Duration::from_secs(seconds) {
            let _ = child.kill();
            let o = child.wait_with_output().unwrap();
            panic!("{command:?} ran over {seconds} s; stderr: {}", String::from_utf8_lossy(&o.stderr));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let o = child.wait_with_output().unwrap();
    let code = o.status.code();
    assert!(
        code.is_some() && code != Some(101) && code != Some(134),
        "{command:?} crashed ({:?}); stderr: {}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// Runs a hostile input that must be refused: status 2 and a message holding `expected`.
pub fn refused(dir: &Path, args: &[&str], seconds: u64, expected: &str) -> String {
    let o = rt_limited(dir, args, seconds);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(2), "rt {args:?}: {err}");
    assert!(err.contains(expected), "rt {args:?}: expected {expected:?} in:\n{err}");
    err
}

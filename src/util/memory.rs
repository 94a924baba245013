//! The memory budget (`--max-memory`): what one run may allocate for what grows with its input.
//! Every count a scene or a command line gives is checked against it before anything is
//! allocated from it, and a refusal says what would have been needed.

/// The share of physical memory the budget defaults to: one half.
pub const DEFAULT_SHARE: u64 = 2;

/// The default budget: half of physical memory, and at most half of the address-space limit
/// (`ulimit -v`) when one is set, since that is what the process can get.
pub fn default_budget() -> u64 {
    let info = rustix::system::sysinfo();
    let physical = (info.totalram as u64).saturating_mul(u64::from(info.mem_unit.max(1)));
    let physical = if physical == 0 { 8 << 30 } else { physical };
    let address_space = rustix::process::getrlimit(rustix::process::Resource::As).current.unwrap_or(u64::MAX);
    (physical / DEFAULT_SHARE).min(address_space / 2)
}

/// Blocks of at least this many bytes get a mapping of their own, returned to the system when
/// they are freed (see [`configure_allocator`]).
pub const OWN_MAPPING_BYTES: usize = 4 << 20;

/// Sets two of the allocator's parameters; glibc only (elsewhere nothing). Call it once, at
/// start-up.
///
/// - Every block of [`OWN_MAPPING_BYTES`] or more is mapped on its own, so that a stage's big
///   arrays go back to the system when it frees them. By default glibc raises that threshold to
///   the size of each mapped block freed (up to 32 MiB), so once the reader has freed its scanned
///   chunks the compile's arrays of that size come from the heap, which keeps what is freed:
///   peak RSS 290 → 274 MB on copies-beast and 321 → 282 MB on bumpy-1m (`/usr/bin/time -f %M
///   rt --threads 2 -q SCENE`).
/// - At most [`ARENAS_PER_CORE`] malloc arenas per core. glibc's default, 8 per core, reserves
///   64 MiB of address space for each arena a thread opens, so `--threads 256` on 2 cores took
///   16 of them (1 GiB) beside its 256 stacks (512 MiB), and on a machine of many cores far more.
pub fn configure_allocator() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        let cores = super::pool::cores();
        let arenas = (ARENAS_PER_CORE * cores).min(libc::c_int::MAX as usize) as libc::c_int;
        // SAFETY: mallopt only sets one of the allocator's parameters; any value is valid.
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, OWN_MAPPING_BYTES as libc::c_int);
            libc::mallopt(libc::M_ARENA_MAX, arenas);
        }
    }
}

/// malloc arenas per core (see [`configure_allocator`]): one for the worker a default run puts
/// on each core and one for the threads beside the workers (the main thread, the reader's).
pub const ARENAS_PER_CORE: usize = 2;

/// Parses a size as a person writes it: a whole number of bytes, or with a binary suffix `K`,
/// `M`, `G`, `T` (optionally followed by `iB` or `B`; case ignored): `512M`, `4GiB`, `1.5G`.
pub fn parse_size(text: &str) -> Result<u64, String> {
    let t = text.trim();
    let split = t.find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap_or(t.len());
    let (number, unit) = t.split_at(split);
    let shift = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "b" => 0,
        "k" | "kb" | "kib" => 10,
        "m" | "mb" | "mib" => 20,
        "g" | "gb" | "gib" => 30,
        "t" | "tb" | "tib" => 40,
        _ => return Err(format!("`{text}` is not a size (expected e.g. 512M, 4G, 1073741824)")),
    };
    let value: f64 =
        number.parse().map_err(|_| format!("`{text}` is not a size (expected e.g. 512M, 4G)"))?;
    let bytes = value * (1u64 << shift) as f64;
    if !(bytes >= 1.0 && bytes < u64::MAX as f64) {
        return Err(format!("`{text}` is not a size from 1 byte to 16 EiB"));
    }
    Ok(bytes as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_with_binary_units() {
        assert_eq!(parse_size("512M"), Ok(512 << 20));
        assert_eq!(parse_size("4GiB"), Ok(4 << 30));
        assert_eq!(parse_size("1.5g"), Ok(3 << 29));
        assert_eq!(parse_size("1000"), Ok(1000));
        assert!(parse_size("lots").is_err() && parse_size("0").is_err() && parse_size("-1G").is_err());
        assert!(default_budget() > 0);
    }
}

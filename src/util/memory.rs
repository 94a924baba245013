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
/// they are freed (see [`configure_allocator`]): 1 GiB, more than any scene file rt reads, so
/// that a million-triangle scene's text, its primitives' boxes and its triangle blocks all come
/// from the heap, where what one stage frees serves the next stage's arrays.
pub const OWN_MAPPING_BYTES: usize = 1 << 30;

/// The threshold [`configure_allocator`] falls back to where glibc refuses
/// [`OWN_MAPPING_BYTES`]: the largest its manual page promises on 64-bit systems (glibc 2.36,
/// Debian 12's, takes 1 GiB).
pub const OWN_MAPPING_FALLBACK_BYTES: usize = 32 << 20;

/// Free memory at the top of the heap beyond which it is returned to the system (see
/// [`configure_allocator`]).
pub const TRIM_BYTES: usize = 64 << 20;

/// Sets three of the allocator's parameters; glibc only (elsewhere nothing). Call it once, at
/// start-up, before any thread is started.
///
/// Every page the system maps anew costs about 1 µs when first touched (measured on the 2-core
/// KVM guests rt is developed on: 1.0–1.6 µs per 4 KiB page), so a run should reuse the pages
/// one stage frees for the next stage's arrays rather than return them and fault in new ones.
/// docs/performance-log.md, "Setup without new pages", has the figures. (Transparent huge pages are
/// not asked for: on these guests a run after a pause got them 25–45% slower, "Huge pages for
/// the large blocks".)
///
/// - One malloc arena for every thread. The compile's stages allocate on the rayon workers; with
///   an arena per thread (glibc's default allows 8 per core), a block freed in one arena serves
///   no allocation from another, so the heap holds more: bumpy-1m peaked at 238 MiB with four
///   arenas against 173–191 MiB with one, both with no blocks mapped on their own. Each arena
///   also reserved 64 MiB of address space. The hot loops do not allocate (each worker keeps
///   its buffers from tile to tile), so the one lock is not contended.
/// - Blocks of [`OWN_MAPPING_BYTES`] or more are mapped on their own and go back to the system
///   when freed; every smaller one comes from the heap. Blocks from 32 MiB were mapped on their
///   own until 2026-12-24: then the 40 MB text of copies-beast was unmapped after the parse and
///   its 35 MB of triangle blocks mapped and touched anew in the compile. From the heap, the
///   big scenes' runs take a fifth to a quarter fewer page faults, and peak lower on two
///   threads (bumpy-1m on one thread 10 MiB higher; docs/performance-log.md, "Every block from the
///   heap"). glibc's default would also raise the threshold to the size of each mapped block
///   freed (up to 32 MiB); a fixed one keeps the run's behaviour independent of the order of
///   frees.
/// - The heap is trimmed only when [`TRIM_BYTES`] are free at its top.
pub fn configure_allocator() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallopt only sets one of the allocator's parameters; any value is valid.
        unsafe {
            libc::mallopt(libc::M_ARENA_MAX, 1);
            if libc::mallopt(libc::M_MMAP_THRESHOLD, OWN_MAPPING_BYTES as libc::c_int) == 0 {
                libc::mallopt(libc::M_MMAP_THRESHOLD, OWN_MAPPING_FALLBACK_BYTES as libc::c_int);
            }
            libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_BYTES as libc::c_int);
        }
    }
}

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

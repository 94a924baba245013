//! The allocator's settings ([`rt::util::memory::configure_allocator`]) take effect on this
//! system's glibc: a block of a million-triangle scene's size comes from the heap, where the next
//! stage reuses its pages, not from a mapping of its own.
//!
//! Its own `main` (`harness = false`): rt configures the allocator before any thread starts,
//! and so must this check, since a thread arena that exists already maps every block over its
//! 64 MiB heap whatever the threshold. It prints libtest's summary line, and takes a name filter
//! and `--list` (`--ignored` lists nothing) as libtest does, for `cargo test` and nextest.

const NAME: &str = "blocks_below_the_threshold_come_from_the_heap";

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.iter().any(|a| a == "--list") {
        if !args.iter().any(|a| a == "--ignored") {
            println!("{NAME}: test");
        }
        return;
    }
    let filters: Vec<String> = args.iter().skip(1).filter(|a| !a.starts_with('-')).cloned().collect();
    if !filters.is_empty() && !filters.iter().any(|f| NAME.contains(f.as_str())) {
        println!("test result: ok. 0 passed; 0 failed; 0 ignored; 0 measured; 1 filtered out");
        return;
    }
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    blocks_below_the_threshold_come_from_the_heap();
    println!("test {NAME} ... ok");
    println!("test result: ok. 1 passed; 0 failed; 0 ignored; 0 measured; 0 filtered out");
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn blocks_below_the_threshold_come_from_the_heap() {
    use rt::util::memory::{OWN_MAPPING_BYTES, configure_allocator};
    use std::hint::black_box;
    configure_allocator();
    // SAFETY: mallinfo2 only reads the allocator's statistics.
    let mapped = || unsafe { libc::mallinfo2() }.hblkhd;
    let before = mapped();
    // 64 MiB: over the 32 MiB from which blocks were mapped on their own until 2026-12-24.
    let block = black_box(Vec::<u8>::with_capacity(64 << 20));
    assert_eq!(mapped(), before, "a 64 MiB block was mapped on its own");
    drop(block);
    // A block that does get a mapping of its own shows in the same statistic (unless the system
    // refuses a whole 1 GiB of address space, which leaves nothing to check).
    // SAFETY: a plain allocation, freed below and never read or written.
    let huge = black_box(unsafe { libc::malloc(OWN_MAPPING_BYTES) });
    if !huge.is_null() {
        assert!(mapped() >= before + OWN_MAPPING_BYTES, "{} bytes mapped for a 1 GiB block", mapped());
        // SAFETY: `huge` came from malloc and is freed once.
        unsafe { libc::free(huge) };
    }
}

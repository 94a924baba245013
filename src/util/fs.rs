//! Reading the files a scene names without surprises: only regular files, bounded in size, and
//! sizes reported as a person reads them.

use std::path::Path;

/// Opens a file that a scene names (or the scene itself) for reading only, and only if it is a
/// regular file: a directory, FIFO, socket or device is refused with an error that says what it
/// is, before anything could block on it or read without end.
pub fn open_regular(path: &Path) -> std::io::Result<std::fs::File> {
    use std::io::{Error, ErrorKind};
    let not_regular = |m: &std::fs::Metadata| -> Option<Error> {
        let t = m.file_type();
        if t.is_file() {
            return None;
        }
        let what = if t.is_dir() {
            "a directory"
        } else {
            #[cfg(unix)]
            {
                use std::os::unix::fs::FileTypeExt;
                if t.is_fifo() {
                    "a FIFO (named pipe)"
                } else if t.is_socket() {
                    "a socket"
                } else if t.is_block_device() || t.is_char_device() {
                    "a device"
                } else {
                    "not a regular file"
                }
            }
            #[cfg(not(unix))]
            "not a regular file"
        };
        let kind = if t.is_dir() { ErrorKind::IsADirectory } else { ErrorKind::InvalidInput };
        Some(Error::new(kind, format!("is {what}, not a regular file")))
    };
    // Looked at before opening, since opening a FIFO blocks until someone writes to it.
    if let Some(e) = not_regular(&std::fs::metadata(path)?) {
        return Err(e);
    }
    let mut options = std::fs::OpenOptions::new();
    options.read(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        // Never block in open (a FIFO swapped in after the check); no effect on regular files.
        options.custom_flags(libc::O_NONBLOCK);
    }
    let file = options.open(path)?;
    // And again on what was opened, in case the path changed in between.
    if let Some(e) = not_regular(&file.metadata()?) {
        return Err(e);
    }
    Ok(file)
}

/// The largest file rt reads whole (a scene or an OBJ mesh): 1 GiB.
pub const MAX_FILE_BYTES: u64 = 1 << 30;

/// Reads a whole regular file (see [`open_regular`]) of at most [`MAX_FILE_BYTES`], refusing a
/// larger one before reading it.
pub fn read_regular(path: &Path) -> std::io::Result<Vec<u8>> {
    use std::io::Read;
    let file = open_regular(path)?;
    let too_large = |len: u64| {
        std::io::Error::new(
            std::io::ErrorKind::FileTooLarge,
            format!(
                "is {} ({len} bytes); rt reads files of at most {}",
                human_bytes(len),
                human_bytes(MAX_FILE_BYTES)
            ),
        )
    };
    let len = file.metadata()?.len();
    if len > MAX_FILE_BYTES {
        return Err(too_large(len));
    }
    let mut bytes = Vec::with_capacity(len as usize);
    // Bounded even if the file grows while it is read.
    file.take(MAX_FILE_BYTES + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > MAX_FILE_BYTES {
        return Err(too_large(bytes.len() as u64));
    }
    Ok(bytes)
}

/// Byte counts as a person reads them: `1.5 GiB` (binary units; whole bytes below 1 KiB). Takes
/// any unsigned count up to `u128`, for sizes computed beyond `u64`.
pub fn human_bytes(bytes: impl Into<u128>) -> String {
    const UNITS: [&str; 9] = ["B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB", "ZiB", "YiB"];
    let bytes: u128 = bytes.into();
    let mut value = bytes as f64;
    let mut unit = 0;
    while value >= 1024.0 && unit + 1 < UNITS.len() {
        value /= 1024.0;
        unit += 1;
    }
    if unit == 0 { format!("{bytes} B") } else { format!("{value:.1} {}", UNITS[unit]) }
}

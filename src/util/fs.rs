//! Files without surprises: reading only regular files, bounded in size, each from the one handle
//! that was checked; writing through a temporary renamed into place, relative to a folder handle
//! opened once ([`OutputDir`]); sizes reported as a person reads them.

use std::path::{Path, PathBuf};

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
    read_regular_on(path, 1)
}

/// [`read_regular`] with a file of [`SHARED_READ_BYTES`] or more read in `threads` slices at
/// once (positioned reads, one thread each, at most one per core), so that the first touches of the buffer's new
/// pages, which cost as much as the copy, are shared out: 42 MiB took 18–21 ms on one thread.
pub fn read_regular_on(path: &Path, threads: usize) -> std::io::Result<Vec<u8>> {
    use std::io::{Read, Seek};
    let mut file = open_regular(path)?;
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
    let threads = threads.min(super::pool::cores());
    let mut bytes = if threads > 1 && len >= SHARED_READ_BYTES {
        let mut bytes = vec![0u8; len as usize];
        read_slices(&file, &mut bytes, threads)?;
        file.seek(std::io::SeekFrom::Start(len))?;
        bytes
    } else {
        Vec::with_capacity(len as usize)
    };
    // The rest (all of it, or what the file grew by since its length was taken), bounded even
    // if the file keeps growing while it is read.
    let read = bytes.len() as u64;
    file.take(MAX_FILE_BYTES + 1 - read).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > MAX_FILE_BYTES {
        return Err(too_large(bytes.len() as u64));
    }
    Ok(bytes)
}

/// Files from this size on are read on several threads by [`read_regular_on`] (scene7's 3.7 MB:
/// 1.66–1.73 → 1.24–1.36 ms on two threads).
pub const SHARED_READ_BYTES: u64 = 1 << 20;

/// Fills `bytes` from the start of `file` in slices, on this thread and up to `threads - 1`
/// helpers, each taking the next slice left; an error if the file ends first (it shrank while it
/// was read). A helper that cannot be started leaves its share to the others.
fn read_slices(file: &std::fs::File, bytes: &mut [u8], threads: usize) -> std::io::Result<()> {
    use std::os::unix::fs::FileExt;
    let slice = bytes.len().div_ceil(threads).next_multiple_of(1 << 16);
    let read = |(i, part): (usize, &mut [u8])| {
        file.read_exact_at(part, (i * slice) as u64).map_err(|e| match e.kind() {
            std::io::ErrorKind::UnexpectedEof => {
                std::io::Error::new(std::io::ErrorKind::UnexpectedEof, "became shorter while it was read")
            }
            _ => e,
        })
    };
    let left = std::sync::Mutex::new(bytes.chunks_mut(slice).enumerate().collect::<Vec<_>>());
    let work = || -> std::io::Result<()> {
        loop {
            let next = left.lock().unwrap_or_else(std::sync::PoisonError::into_inner).pop();
            match next {
                Some(part) => read(part)?,
                None => return Ok(()),
            }
        }
    };
    std::thread::scope(|scope| {
        let helpers: Vec<_> = (1..threads)
            .filter_map(|_| {
                std::thread::Builder::new().name("rt-read".to_string()).spawn_scoped(scope, work).ok()
            })
            .collect();
        let mut result = work();
        for helper in helpers {
            // A helper that cannot be joined panicked: pass the panic on.
            result = result.and(helper.join().unwrap_or_else(|p| std::panic::resume_unwind(p)));
        }
        result
    })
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

/// The folder a command writes into, opened once before any work, so that every file is created
/// and renamed relative to that handle (`openat`, `renameat`): nothing renamed or swapped along
/// the path during a render can move the write elsewhere.
///
/// Files are written to a temporary `.NAME.rt-PID.tmp` in the folder, synced, and renamed onto
/// `NAME` only when complete; on any error the temporary is removed and `NAME` is untouched.
/// Temporaries of the same name left by processes that no longer run (killed by SIGKILL, or by a
/// second Ctrl-C) are removed first; those of a live process are left alone.
#[derive(Debug)]
pub struct OutputDir {
    fd: rustix::fd::OwnedFd,
}

/// Why [`OutputDir::open_confined`] refused a folder.
#[derive(Debug)]
pub enum ConfineError {
    /// A component of the path is a symbolic link (named) or not a folder.
    Link(PathBuf),
    /// The folder could not be opened (missing, permissions).
    Io(std::io::Error),
}

impl OutputDir {
    /// Opens `folder` (empty for the working folder) as the command line names it.
    pub fn open(folder: &Path) -> std::io::Result<OutputDir> {
        use rustix::fs::{Mode, OFlags};
        let folder = if folder.as_os_str().is_empty() { Path::new(".") } else { folder };
        let fd =
            rustix::fs::open(folder, OFlags::RDONLY | OFlags::DIRECTORY | OFlags::CLOEXEC, Mode::empty())?;
        Ok(OutputDir { fd })
    }

    /// The folder of `path`, opened as [`OutputDir::open`] does.
    pub fn of(path: &Path) -> std::io::Result<OutputDir> {
        OutputDir::open(path.parent().unwrap_or(Path::new("")))
    }

    /// Opens `relative` (already checked to stay inside, see `render::check_inside`) below
    /// `root`: `root` is opened once, then each component relative to the folder before it with
    /// `O_NOFOLLOW`, so that a symbolic link at any component below the root is refused. `..`
    /// steps back to the folder opened before, never through the file system.
    pub fn open_confined(root: &Path, relative: &Path) -> Result<OutputDir, ConfineError> {
        use rustix::fs::{AtFlags, FileType, Mode, OFlags};
        use std::path::Component;
        let mut stack = vec![OutputDir::open(root).map_err(ConfineError::Io)?.fd];
        let mut walked = PathBuf::new();
        for component in relative.components() {
            match component {
                Component::Normal(name) => {
                    walked.push(name);
                    let top = stack.last().expect("the root stays on the stack");
                    let flags = OFlags::RDONLY | OFlags::DIRECTORY | OFlags::NOFOLLOW | OFlags::CLOEXEC;
                    match rustix::fs::openat(top, name, flags, Mode::empty()) {
                        Ok(fd) => stack.push(fd),
                        Err(e) => {
                            let is_link = rustix::fs::statat(top, name, AtFlags::SYMLINK_NOFOLLOW)
                                .is_ok_and(|s| FileType::from_raw_mode(s.st_mode) != FileType::Directory);
                            return Err(if is_link {
                                ConfineError::Link(walked)
                            } else {
                                ConfineError::Io(e.into())
                            });
                        }
                    }
                }
                Component::ParentDir if stack.len() > 1 => {
                    stack.pop();
                    walked.pop();
                }
                Component::CurDir => {}
                _ => return Err(ConfineError::Link(walked)),
            }
        }
        Ok(OutputDir { fd: stack.pop().expect("the root stays on the stack") })
    }

    /// Whether the entry `name` of this folder is a symbolic link.
    pub fn is_link(&self, name: &std::ffi::OsStr) -> bool {
        use rustix::fs::{AtFlags, FileType};
        rustix::fs::statat(&self.fd, name, AtFlags::SYMLINK_NOFOLLOW)
            .is_ok_and(|s| FileType::from_raw_mode(s.st_mode) == FileType::Symlink)
    }

    /// Whether writing `name` here would replace the file `input` (the same file, by device and
    /// inode, through whatever path or link).
    pub fn holds(&self, name: &std::ffi::OsStr, input: &Path) -> bool {
        use std::os::unix::fs::MetadataExt;
        let (Ok(here), Ok(there)) =
            (rustix::fs::statat(&self.fd, name, rustix::fs::AtFlags::empty()), std::fs::metadata(input))
        else {
            return false;
        };
        here.st_dev == there.dev() && here.st_ino == there.ino()
    }

    /// Writes `name` in this folder through a temporary: `encode` fills it, it is synced and
    /// renamed into place. `io` turns an I/O error into the caller's error.
    pub fn write<E>(
        &self,
        name: &std::ffi::OsStr,
        encode: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> Result<(), E>,
        io: impl Fn(std::io::Error) -> E,
    ) -> Result<(), E> {
        use rustix::fs::{AtFlags, Mode, OFlags};
        let name = name.to_string_lossy().into_owned();
        self.remove_stale_temporaries(&name);
        let tmp = temporary_name(&name, std::process::id());
        let result = (|| {
            let flags = OFlags::WRONLY | OFlags::CREATE | OFlags::EXCL | OFlags::NOFOLLOW | OFlags::CLOEXEC;
            let mode = Mode::from_raw_mode(0o644);
            let fd = match rustix::fs::openat(&self.fd, tmp.as_str(), flags, mode) {
                // A temporary of a process of our id that died: ours to replace.
                Err(rustix::io::Errno::EXIST) => {
                    rustix::fs::unlinkat(&self.fd, tmp.as_str(), AtFlags::empty())
                        .map_err(|e| io(e.into()))?;
                    rustix::fs::openat(&self.fd, tmp.as_str(), flags, mode)
                }
                other => other,
            }
            .map_err(|e| io(e.into()))?;
            let mut w = std::io::BufWriter::new(std::fs::File::from(fd));
            encode(&mut w)?;
            let file = w.into_inner().map_err(|e| io(e.into_error()))?;
            file.sync_all().map_err(&io)?;
            rustix::fs::renameat(&self.fd, tmp.as_str(), &self.fd, name.as_str()).map_err(|e| io(e.into()))
        })();
        if result.is_err() {
            let _ = rustix::fs::unlinkat(&self.fd, tmp.as_str(), AtFlags::empty());
        }
        result
    }

    /// Removes `.NAME.rt-PID.tmp` files of processes that no longer run: only regular files of
    /// our own user, never a link, never a live process's.
    fn remove_stale_temporaries(&self, name: &str) {
        use rustix::fs::{AtFlags, FileType};
        let prefix = format!(".{name}.rt-");
        let Ok(dir) = rustix::fs::Dir::read_from(&self.fd) else { return };
        let me = rustix::process::geteuid().as_raw();
        for entry in dir.flatten() {
            let Ok(file) = entry.file_name().to_str() else { continue };
            let Some(pid) = file.strip_prefix(&prefix).and_then(|r| r.strip_suffix(".tmp")) else { continue };
            let Some(pid) = pid.parse::<i32>().ok().and_then(rustix::process::Pid::from_raw) else {
                continue;
            };
            if pid.as_raw_pid() as u32 == std::process::id()
                || rustix::process::test_kill_process(pid) != Err(rustix::io::Errno::SRCH)
            {
                continue;
            }
            let ours = rustix::fs::statat(&self.fd, file, AtFlags::SYMLINK_NOFOLLOW)
                .is_ok_and(|s| FileType::from_raw_mode(s.st_mode) == FileType::RegularFile && s.st_uid == me);
            if ours {
                let _ = rustix::fs::unlinkat(&self.fd, file, AtFlags::empty());
            }
        }
    }
}

/// The temporary name beside `name` of process `pid`.
pub fn temporary_name(name: &str, pid: u32) -> String {
    format!(".{name}.rt-{pid}.tmp")
}

/// Writes `path` through a temporary in its folder (see [`OutputDir`]), with `io` mapping errors.
pub fn write_atomically<E>(
    path: &Path,
    encode: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> Result<(), E>,
    io: impl Fn(std::io::Error) -> E,
) -> Result<(), E> {
    let name = path.file_name().ok_or_else(|| io(std::io::Error::other("names a folder, not a file")))?;
    OutputDir::of(path).map_err(&io)?.write(name, encode, io)
}

/// A file a command would write is one it reads: refused before anything is written.
#[derive(Debug, thiserror::Error)]
#[error("{}: would overwrite {input}, which this command reads; name another file", .path.display())]
pub struct OverInput {
    pub path: PathBuf,
    /// What the file is to the command, e.g. `the scene file`.
    pub input: &'static str,
}

/// Whether paths `a` and `b` name one file, existing or not: the same existing file
/// ([`same_file`]), or the same name in the same existing folder.
pub fn same_place(a: &Path, b: &Path) -> bool {
    fn folder(p: &Path) -> &Path {
        p.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."))
    }
    same_file(a, b)
        || (a.file_name().is_some() && a.file_name() == b.file_name() && same_file(folder(a), folder(b)))
}

/// Whether `a` and `b` are the same existing file (device and inode, through any path or link).
pub fn same_file(a: &Path, b: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (std::fs::metadata(a), std::fs::metadata(b)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

//! Paths in shared places (the temp directory, `/dev/shm`) that another user could have made
//! first. Directories are created 0700 and checked before use (a real directory, not a
//! symlink, owned by this user, writable by nobody else); files are opened without following
//! symlinks and checked on their descriptor; a run's liveness is an `flock`, not a process
//! name.

use std::fmt;
use std::fs::{DirBuilder, File, OpenOptions};
use std::os::fd::AsRawFd;
use std::os::unix::fs::{DirBuilderExt, MetadataExt, OpenOptionsExt};
use std::path::{Path, PathBuf};

/// Why a shared path was refused.
#[derive(Debug)]
pub enum OwnedError {
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    Symlink(PathBuf),
    NotADirectory(PathBuf),
    NotAFile(PathBuf),
    Owner {
        path: PathBuf,
        owner: u32,
        us: u32,
    },
    /// Group or others may write: anything in it could have been put there by them.
    Writable {
        path: PathBuf,
        mode: u32,
    },
}

impl fmt::Display for OwnedError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io { path, source } => write!(f, "{}: {source}", path.display()),
            Self::Symlink(p) => write!(f, "{} is a symlink; refusing to follow it", p.display()),
            Self::NotADirectory(p) => write!(f, "{} is not a directory", p.display()),
            Self::NotAFile(p) => write!(f, "{} is not a regular file", p.display()),
            Self::Owner { path, owner, us } => write!(
                f,
                "{} belongs to uid {owner}, not to this user (uid {us}); refusing to use it \
                 (remove it, or have its owner remove it)",
                path.display()
            ),
            Self::Writable { path, mode } => write!(
                f,
                "{} is writable by others (mode {mode:04o}); refusing to use it (remove it)",
                path.display()
            ),
        }
    }
}

impl std::error::Error for OwnedError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> OwnedError + '_ {
    move |source| OwnedError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The effective user id.
pub fn euid() -> u32 {
    // SAFETY: geteuid has no preconditions.
    unsafe { libc::geteuid() }
}

/// Makes files this process creates owner-only (0600, directories 0700), for everything it
/// and its children create afterwards: the run folder, the run log, iceoryx2's sockets.
pub fn owner_only_umask() {
    // SAFETY: umask has no preconditions; it only changes this process's mask.
    unsafe { libc::umask(0o077) };
}

/// Checks that `path` is a directory of this user that nobody else can write, without
/// following a symlink.
pub fn check_dir(path: &Path) -> Result<(), OwnedError> {
    let meta = std::fs::symlink_metadata(path).map_err(io(path))?;
    if meta.file_type().is_symlink() {
        return Err(OwnedError::Symlink(path.to_path_buf()));
    }
    if !meta.is_dir() {
        return Err(OwnedError::NotADirectory(path.to_path_buf()));
    }
    if meta.uid() != euid() {
        return Err(OwnedError::Owner {
            path: path.to_path_buf(),
            owner: meta.uid(),
            us: euid(),
        });
    }
    let mode = meta.mode() & 0o7777;
    if mode & 0o022 != 0 {
        return Err(OwnedError::Writable {
            path: path.to_path_buf(),
            mode,
        });
    }
    Ok(())
}

/// Creates `path` (its parent must exist) mode 0700 if it is not there, then [`check_dir`]s
/// it; a directory of ours that others may read or enter is tightened to 0700 through its
/// descriptor.
pub fn owner_only_dir(path: &Path) -> Result<(), OwnedError> {
    match DirBuilder::new().mode(0o700).create(path) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(e) => return Err(io(path)(e)),
    }
    check_dir(path)?;
    let dir = OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_DIRECTORY | libc::O_NOFOLLOW)
        .open(path)
        .map_err(io(path))?;
    let meta = dir.metadata().map_err(io(path))?;
    if meta.uid() != euid() {
        return Err(OwnedError::Owner {
            path: path.to_path_buf(),
            owner: meta.uid(),
            us: euid(),
        });
    }
    // SAFETY: fchmod on a descriptor this function owns.
    if meta.mode() & 0o077 != 0 && unsafe { libc::fchmod(dir.as_raw_fd(), 0o700) } != 0 {
        return Err(io(path)(std::io::Error::last_os_error()));
    }
    Ok(())
}

/// An output folder (`--out`): its missing parents made, then [`owner_only_dir`]. One that
/// exists is used only if it is ours, not a symlink and writable by nobody else (anything in
/// a folder others could write to may be theirs: a symlink to follow, a FIFO to block on).
pub fn output_dir(path: &Path) -> Result<(), OwnedError> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(io(parent))?;
    }
    owner_only_dir(path)
}

/// Writes `bytes` to `path` as a file of ours: created 0600 or truncated, never through a
/// symlink, never blocking on a FIFO ([`open_own_file`]). A write that fails (a full disk)
/// leaves no file behind rather than a truncated one.
pub fn write_own_file(path: &Path, bytes: &[u8]) -> Result<(), OwnedError> {
    use std::io::Write;
    let mut f = open_own_file(path, true)?;
    f.set_len(0).map_err(io(path))?;
    f.write_all(bytes).map_err(|e| {
        let _ = std::fs::remove_file(path);
        io(path)(e)
    })
}

/// `std::fs::write`, except that a write that fails (a full disk) leaves no file behind: an
/// empty or cut-off report, histogram or summary would read as a real one.
pub fn write_whole(path: &Path, bytes: impl AsRef<[u8]>) -> std::io::Result<()> {
    std::fs::write(path, bytes).inspect_err(|_| {
        let _ = std::fs::remove_file(path);
    })
}

/// Opens a regular file of ours without following a symlink (`O_NOFOLLOW`), checking the
/// owner on the descriptor (so a file swapped in between cannot be the one checked).
pub fn open_own_file(path: &Path, create: bool) -> Result<File, OwnedError> {
    let file = OpenOptions::new()
        .read(true)
        .write(true)
        .create(create)
        .mode(0o600)
        .custom_flags(libc::O_NOFOLLOW | libc::O_NONBLOCK)
        .open(path)
        .map_err(|e| {
            if e.raw_os_error() == Some(libc::ELOOP) {
                OwnedError::Symlink(path.to_path_buf())
            } else {
                io(path)(e)
            }
        })?;
    let meta = file.metadata().map_err(io(path))?;
    if !meta.is_file() {
        return Err(OwnedError::NotAFile(path.to_path_buf()));
    }
    if meta.uid() != euid() {
        return Err(OwnedError::Owner {
            path: path.to_path_buf(),
            owner: meta.uid(),
            us: euid(),
        });
    }
    Ok(file)
}

/// Makes a file of ours owner-only through its descriptor: for the one file iceoryx2 gives
/// global access on purpose (its node-counter segment), which the umask cannot reach.
pub fn restrict_file(path: &Path) -> Result<(), OwnedError> {
    let file = open_own_file(path, false)?;
    // SAFETY: fchmod on a descriptor this function owns.
    if unsafe { libc::fchmod(file.as_raw_fd(), 0o600) } != 0 {
        return Err(io(path)(std::io::Error::last_os_error()));
    }
    Ok(())
}

/// An `flock` held for as long as this value lives (the descriptor closes with it).
#[derive(Debug)]
pub struct Lock {
    file: File,
    path: PathBuf,
}

/// What a flock on an opened lock file came to.
enum Taken {
    Held(Lock),
    /// Another process holds it.
    Busy,
    /// Locked, but its name now leads to another file (removed by its holder meanwhile).
    Unnamed,
}

/// How often [`Lock::try_take`] takes a lock whose name was removed meanwhile before it gives up.
const LOCK_TRIES: usize = 8;

/// Whether `path` still names the file `file` has open (same device and inode).
fn still_named(file: &File, path: &Path) -> Result<bool, OwnedError> {
    let held = file.metadata().map_err(io(path))?;
    match std::fs::symlink_metadata(path) {
        Ok(now) => Ok(now.dev() == held.dev() && now.ino() == held.ino()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(false),
        Err(e) => Err(io(path)(e)),
    }
}

impl Lock {
    /// Takes the lock on `path` (created 0600 if missing) without waiting: `Ok(None)` when
    /// another process holds it (any other process for `exclusive`, an exclusive holder for
    /// shared).
    pub fn try_take(path: &Path, exclusive: bool) -> Result<Option<Lock>, OwnedError> {
        let op = if exclusive {
            libc::LOCK_EX
        } else {
            libc::LOCK_SH
        };
        // A holder's `remove` unlinks the name before it lets go: a file opened before that
        // can be locked after it, on a name a newer lock file now has. So the lock counts only
        // if the name still leads to the file locked; else once more on the new file.
        for _ in 0..LOCK_TRIES {
            match Self::take_open(open_own_file(path, true)?, path, op)? {
                Taken::Held(lock) => return Ok(Some(lock)),
                Taken::Busy => return Ok(None),
                Taken::Unnamed => {}
            }
        }
        // Taken and removed again every time: others are busy with it.
        Ok(None)
    }

    /// flock(`op`) on `file`, opened from `path`.
    fn take_open(file: File, path: &Path, op: libc::c_int) -> Result<Taken, OwnedError> {
        // SAFETY: flock on a descriptor this value owns.
        if unsafe { libc::flock(file.as_raw_fd(), op | libc::LOCK_NB) } != 0 {
            let e = std::io::Error::last_os_error();
            if e.raw_os_error() == Some(libc::EWOULDBLOCK) {
                return Ok(Taken::Busy);
            }
            return Err(io(path)(e));
        }
        if !still_named(&file, path)? {
            return Ok(Taken::Unnamed);
        }
        Ok(Taken::Held(Lock {
            file,
            path: path.to_path_buf(),
        }))
    }

    /// Removes the lock file while still holding it, then releases it. Whoever opened the
    /// file before holds a lock on a name nobody else can find; whoever comes after makes a
    /// new one.
    pub fn remove(self) {
        let _ = std::fs::remove_file(&self.path);
        drop(self.file);
    }
}

/// Free bytes for an unprivileged writer on the filesystem that holds `path`.
pub fn free_bytes(path: &Path) -> Result<u64, OwnedError> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(path.as_os_str().as_bytes()).map_err(|_| OwnedError::Io {
        path: path.to_path_buf(),
        source: std::io::Error::from(std::io::ErrorKind::InvalidInput),
    })?;
    // SAFETY: a zeroed statvfs is a valid out-parameter; c is a valid C string.
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    if unsafe { libc::statvfs(c.as_ptr(), &mut st) } != 0 {
        return Err(io(path)(std::io::Error::last_os_error()));
    }
    Ok(st.f_bavail as u64 * st.f_frsize as u64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("vfx_owned_{}_{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        owner_only_dir(&d).unwrap();
        d
    }

    #[test]
    fn a_new_directory_is_owner_only() {
        let d = scratch("new");
        let m = std::fs::symlink_metadata(&d).unwrap();
        assert_eq!(m.mode() & 0o777, 0o700);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_symlink_or_a_world_writable_directory_is_refused() {
        let d = scratch("refuse");
        let target = d.join("target");
        owner_only_dir(&target).unwrap();
        let link = d.join("link");
        std::os::unix::fs::symlink(&target, &link).unwrap();
        assert!(matches!(check_dir(&link), Err(OwnedError::Symlink(_))));
        assert!(matches!(owner_only_dir(&link), Err(OwnedError::Symlink(_))));
        std::fs::set_permissions(&target, std::fs::Permissions::from_mode(0o777)).unwrap();
        let e = check_dir(&target).unwrap_err();
        assert!(matches!(e, OwnedError::Writable { mode: 0o777, .. }), "{e}");
        // Readable by others but ours: tightened, not refused.
        std::fs::set_permissions(&target, std::fs::Permissions::from_mode(0o755)).unwrap();
        owner_only_dir(&target).unwrap();
        let m = std::fs::symlink_metadata(&target).unwrap();
        assert_eq!(m.mode() & 0o777, 0o700);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_file_is_opened_without_following_a_symlink() {
        let d = scratch("file");
        let target = d.join("target");
        std::fs::write(&target, b"x").unwrap();
        std::fs::set_permissions(&target, std::fs::Permissions::from_mode(0o644)).unwrap();
        let link = d.join("link");
        std::os::unix::fs::symlink(&target, &link).unwrap();
        assert!(matches!(restrict_file(&link), Err(OwnedError::Symlink(_))));
        let m = std::fs::metadata(&target).unwrap();
        assert_eq!(m.mode() & 0o777, 0o644, "the symlink's target was changed");
        restrict_file(&target).unwrap();
        assert_eq!(std::fs::metadata(&target).unwrap().mode() & 0o777, 0o600);
        std::fs::remove_dir_all(&d).unwrap();
    }

    /// An output folder is made 0700 with its parents; one that is a symlink, not a folder,
    /// writable by others or another user's is refused by name; a file of the run is never
    /// written through a symlink or blocked on as a FIFO.
    #[test]
    fn an_output_folder_is_ours_or_refused_and_its_files_are_ours() {
        let d = scratch("out");
        let fresh = d.join("runs").join("a");
        output_dir(&fresh).unwrap();
        let mode = std::fs::symlink_metadata(&fresh).unwrap().mode() & 0o777;
        assert_eq!(mode, 0o700);
        output_dir(&fresh).unwrap();
        let open = d.join("open");
        std::fs::create_dir(&open).unwrap();
        std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o777)).unwrap();
        assert!(matches!(
            output_dir(&open),
            Err(OwnedError::Writable { .. })
        ));
        let link = d.join("link");
        std::os::unix::fs::symlink(&fresh, &link).unwrap();
        assert!(matches!(output_dir(&link), Err(OwnedError::Symlink(_))));
        let file = d.join("file");
        std::fs::write(&file, b"x").unwrap();
        assert!(matches!(
            output_dir(&file),
            Err(OwnedError::NotADirectory(_))
        ));
        // Another user's (the CI runs as root, which can give it away).
        let theirs = d.join("theirs");
        std::fs::create_dir(&theirs).unwrap();
        std::os::unix::fs::chown(&theirs, Some(65534), Some(65534)).expect("chown (as root)");
        let e = output_dir(&theirs).unwrap_err();
        assert!(matches!(e, OwnedError::Owner { owner: 65534, .. }), "{e}");
        assert!(e.to_string().contains("belongs to uid 65534"), "{e}");
        // Files: written and rewritten; a symlink or a FIFO in their place refused at once.
        let f = fresh.join("scenario.toml");
        write_own_file(&f, b"long text").unwrap();
        write_own_file(&f, b"short").unwrap();
        assert_eq!(std::fs::read(&f).unwrap(), b"short");
        assert_eq!(std::fs::symlink_metadata(&f).unwrap().mode() & 0o777, 0o600);
        let target = d.join("target");
        std::fs::write(&target, b"theirs").unwrap();
        let l = fresh.join("report.json");
        std::os::unix::fs::symlink(&target, &l).unwrap();
        assert!(matches!(
            write_own_file(&l, b"x"),
            Err(OwnedError::Symlink(_))
        ));
        assert_eq!(std::fs::read(&target).unwrap(), b"theirs");
        let fifo = fresh.join("fifo");
        let c = std::ffi::CString::new(fifo.as_os_str().as_encoded_bytes()).unwrap();
        // SAFETY: mkfifo with a valid C string.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        assert!(matches!(
            write_own_file(&fifo, b"x"),
            Err(OwnedError::NotAFile(_))
        ));
        let _ = std::fs::remove_dir_all(&d);
    }

    /// A lock file opened before its holder removed it is not the lock any more: a lock
    /// taken on it would sit beside the one on the new file of that name.
    #[test]
    fn a_lock_file_removed_under_an_opener_does_not_count() {
        let d = scratch("lock_race");
        let p = d.join("x.lock");
        let a = Lock::try_take(&p, true).unwrap().expect("free");
        let early = open_own_file(&p, false).unwrap();
        assert!(still_named(&early, &p).unwrap());
        assert!(matches!(
            Lock::take_open(open_own_file(&p, false).unwrap(), &p, libc::LOCK_EX).unwrap(),
            Taken::Busy
        ));
        a.remove();
        // The name's next taker gets a new file.
        let b = Lock::try_take(&p, true).unwrap().expect("a new lock file");
        assert!(still_named(&b.file, &p).unwrap());
        // The holder let go: the early opener's flock succeeds, on a file whose name is
        // another's now: not the lock.
        assert!(matches!(
            Lock::take_open(early, &p, libc::LOCK_EX).unwrap(),
            Taken::Unnamed
        ));
        assert!(Lock::try_take(&p, true).unwrap().is_none(), "b holds it");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn of_two_exclusive_locks_one_wins_and_shared_ones_coexist() {
        let d = scratch("lock");
        let p = d.join("run.lock");
        let a = Lock::try_take(&p, true)
            .unwrap()
            .expect("the first takes it");
        assert!(Lock::try_take(&p, true).unwrap().is_none());
        assert!(Lock::try_take(&p, false).unwrap().is_none());
        drop(a);
        let s1 = Lock::try_take(&p, false).unwrap().expect("shared");
        let s2 = Lock::try_take(&p, false).unwrap().expect("shared twice");
        assert!(Lock::try_take(&p, true).unwrap().is_none());
        drop((s1, s2));
        let b = Lock::try_take(&p, true).unwrap().expect("free again");
        b.remove();
        assert!(!p.exists());
        std::fs::remove_dir_all(&d).unwrap();
    }
}

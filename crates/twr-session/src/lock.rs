//! One writer per session folder: an OS lock on `.NAME.twr-lock` beside it
//! ([`crate::layout::lock_path`]), naming its holder.

use std::path::{Path, PathBuf};

use crate::error::{io_at, io_error, SessionError};
use crate::layout::{lock_path, parent_of};

/// An exclusive OS lock (`flock`/`LockFileEx` through [`std::fs::File::try_lock`]) on
/// one session folder, held while a command writes it: `twr run`, `run --resume`,
/// `session init` and `session next`. A second writer is refused at once with
/// [`SessionError::Locked`], naming the holder's pid and command line, which the holder
/// writes into the lock file. The OS releases the lock when the holder exits, however
/// it ends (a SIGKILL included), so a stale lock never blocks a session.
#[derive(Debug)]
pub struct SessionLock {
    file: std::fs::File,
    path: PathBuf,
}

impl SessionLock {
    /// Takes the lock of `dir` (creating the folder it is in, if needed) or refuses.
    pub fn acquire(dir: &Path) -> Result<Self, SessionError> {
        use std::io::{Read, Seek, Write};
        let path = lock_path(dir);
        let parent = parent_of(dir);
        std::fs::create_dir_all(&parent).map_err(io_at(&parent))?;
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(io_at(&path))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let mut holder = String::new();
                let _ = file.read_to_string(&mut holder);
                let holder = holder.trim();
                return Err(SessionError::Locked {
                    dir: dir.to_path_buf(),
                    holder: if holder.is_empty() {
                        "a twr process that is just starting".into()
                    } else {
                        holder.to_string()
                    },
                });
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(io_error(&path, e)),
        }
        let me = format!("pid {}: {}", std::process::id(), command_line());
        file.set_len(0)
            .and_then(|_| file.rewind())
            .and_then(|_| file.write_all(me.as_bytes()))
            .and_then(|_| file.flush())
            .map_err(io_at(&path))?;
        Ok(Self { file, path })
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for SessionLock {
    fn drop(&mut self) {
        // The holder's line is cleared before the lock is released; closing the file
        // releases it in any case.
        let _ = self.file.set_len(0);
        let _ = self.file.unlock();
    }
}

/// This process's command line, as the lock file names its holder.
fn command_line() -> String {
    let args: Vec<String> = std::env::args().collect();
    let mut line = args.join(" ");
    if let Some(first) = args.first() {
        // The program's own name, not its build path.
        let name = Path::new(first)
            .file_name()
            .map_or(first.clone(), |n| n.to_string_lossy().into_owned());
        line = std::iter::once(name)
            .chain(args.iter().skip(1).cloned())
            .collect::<Vec<_>>()
            .join(" ");
    }
    line
}

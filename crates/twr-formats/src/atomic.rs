//! Atomic, durable file writes and renames: write beside the target, fsync, rename over
//! it, fsync the folder.
//!
//! Every file twr writes, and every step a session commits, goes through this module:
//! [`write_atomic`] (and its users [`write_atomic_file`], [`write_bytes_atomic`]) for a
//! file written whole, [`rename_durably`] for a file or folder staged by the caller and
//! put into place in one rename, [`sync_dir`] for a folder whose entries the caller
//! changed otherwise (a file removed, a folder created).
//!
//! # What is assumed of the file system
//!
//! In the spirit of redb's `docs/design.md`, the guarantees below hold only as far as
//! these assumptions do:
//!
//! - **Rename is atomic within one file system** (POSIX `rename(2)`): a reader of the
//!   destination sees the old file or the new one, never a mix and never nothing. The
//!   temporary file is therefore made in the destination's own folder; a rename across
//!   file systems fails (`EXDEV`) rather than copying.
//! - **Rename is not durable by itself.** A file's data may reach the disk after the
//!   rename that names it (ext4 with `noauto_da_alloc`, XFS, btrfs), and the rename
//!   lives in the folder, which has its own dirty state. So the data are fsynced
//!   *before* the rename, and the folder *after* it.
//! - **`fsync` on a file** (`File::sync_all`) makes its data and metadata durable once it
//!   returns, provided the drive honours cache flushes (a drive whose write cache lies
//!   defeats any program; Rust's `sync_all` issues `F_FULLFSYNC` on Apple systems,
//!   whose plain `fsync` does not flush the drive).
//! - **`fsync` on a folder** (a folder opened read-only, then `sync_all`) makes its
//!   entries durable: names created, renamed into it or removed from it. POSIX leaves
//!   this to the implementation; Linux's ext4, XFS and btrfs, and the BSDs, do it.
//! - A rename between two folders changes both: both are fsynced.
//! - Network file systems are taken as they come: their atomicity and durability are
//!   whatever the server gives.
//!
//! With these, after a power cut the destination holds either the old content or the
//! complete new one, and once a function here has returned `Ok` the new one stays.
//!
//! # Elsewhere than Unix
//!
//! Windows cannot open a folder as a file through the standard library, so [`sync_dir`]
//! does nothing there: the rename (`MoveFileExW`, replacing) is still atomic on NTFS,
//! and NTFS journals it, but when the journal reaches the disk is not promised. A rename
//! may then be lost in a power cut (the old file comes back whole); a half-written file
//! is still never seen. Files are fsynced (`FlushFileBuffers`) on every platform.

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::Path;

/// Renames `staged` (a file or a folder) to `dest` durably: `staged` is fsynced (a
/// file's data, or a folder's entries), renamed over `dest` (an existing file is
/// replaced atomically; an existing folder only when empty, as `rename(2)` does), and
/// the folders of both are fsynced (see the module documentation for what that
/// guarantees, and on which file systems).
///
/// The files inside a staged folder must have been made durable by whoever wrote them
/// (each written with [`write_atomic`], say): this fsyncs the folder itself, not its
/// tree. `staged` and `dest` must be on one file system.
///
/// On an error before the rename, `dest` is untouched and `staged` is left where it is
/// (the caller decides whether to remove it). On an error after the rename (fsyncing
/// the folders), `dest` holds the new content but may not survive a power cut. The
/// error is the operating system's, of the step that failed; the caller names the path.
pub fn rename_durably(staged: &Path, dest: &Path) -> std::io::Result<()> {
    sync_entry(staged)?;
    rename_and_sync_folders(staged, dest)
}

/// Fsyncs the folder `dir`, so that the entries created, renamed into it or removed
/// from it survive a power cut (see the module documentation). Does nothing, and
/// succeeds, where the platform cannot open a folder (Windows).
pub fn sync_dir(dir: &Path) -> std::io::Result<()> {
    #[cfg(unix)]
    {
        File::open(dir)?.sync_all()
    }
    #[cfg(not(unix))]
    {
        let _ = dir;
        Ok(())
    }
}

/// Fsyncs a file's data, or a folder's entries.
fn sync_entry(path: &Path) -> std::io::Result<()> {
    if path.is_dir() {
        return sync_dir(path);
    }
    // Unix fsyncs a file opened read-only (which also works for a read-only file);
    // Windows' FlushFileBuffers needs write access.
    OpenOptions::new()
        .read(true)
        .write(cfg!(not(unix)))
        .open(path)?
        .sync_all()
}

/// The folder an entry stands in (`.` for a bare name).
fn folder_of(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// Renames `from` to `to` (already synced) and fsyncs the folder of each.
fn rename_and_sync_folders(from: &Path, to: &Path) -> std::io::Result<()> {
    std::fs::rename(from, to)?;
    let (old, new) = (folder_of(from), folder_of(to));
    sync_dir(new)?;
    if old != new {
        sync_dir(old)?;
    }
    Ok(())
}

/// Writes `path` atomically: `fill` writes into a temporary file in the same folder,
/// which is flushed, fsynced and renamed onto `path` only if `fill` succeeds; the
/// folder is fsynced after the rename, so the new file survives a power cut once this
/// returns (see the module documentation). On an error before the rename the
/// temporary file is removed and `path` is untouched.
pub fn write_atomic<E>(
    path: &Path,
    fill: impl FnOnce(&mut dyn Write) -> Result<(), E>,
) -> Result<(), AtomicError<E>> {
    write_atomic_file(path, |w| fill(w))
}

/// [`write_atomic`] for writers that also seek (a header rewritten once the data are
/// written, as the streaming RPC III writer does): `fill` gets the buffered temporary
/// file itself.
pub fn write_atomic_file<E>(
    path: &Path,
    fill: impl FnOnce(&mut BufWriter<File>) -> Result<(), E>,
) -> Result<(), AtomicError<E>> {
    let tmp = tempfile::Builder::new()
        .prefix(".twr-")
        .suffix(".tmp")
        .tempfile_in(folder_of(path))
        .map_err(|e| AtomicError::Io(without_path(e)))?;
    let (file, tmp_path) = tmp.into_parts();
    // Dropping `tmp_path` on an error below removes the temporary file.
    let mut w = BufWriter::with_capacity(1 << 20, file);
    fill(&mut w).map_err(AtomicError::Fill)?;
    w.flush().map_err(AtomicError::Io)?;
    let file = w
        .into_inner()
        .map_err(|e| AtomicError::Io(e.into_error()))?;
    make_ordinary(&file).map_err(AtomicError::Io)?;
    file.sync_all().map_err(AtomicError::Io)?;
    drop(file);
    // An ordinary file from here on (on Windows, `keep` also clears the temporary
    // attribute), renamed by the same step as every staged entry; removed by hand if
    // that fails.
    let tmp = tmp_path
        .keep()
        .map_err(|e| AtomicError::Io(without_path(e.error)))?;
    rename_and_sync_folders(&tmp, path).map_err(|e| {
        if tmp.exists() {
            let _ = std::fs::remove_file(&tmp);
        }
        AtomicError::Io(e)
    })
}

/// Temporary files are created private (0600); a result file is an ordinary file,
/// readable like any other the user writes (0644).
fn make_ordinary(file: &File) -> std::io::Result<()> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        file.set_permissions(std::fs::Permissions::from_mode(0o644))
    }
    #[cfg(not(unix))]
    {
        let _ = file;
        Ok(())
    }
}

/// `e` without the temporary file's path that `tempfile` appends (`... at path "..."`):
/// the caller names the file the user asked for, and a `.twr-XXXX.tmp` name in a
/// message only puzzles (the temporary file is gone by the time it is read). The OS
/// error's own text and kind stay.
pub fn without_path(e: std::io::Error) -> std::io::Error {
    if e.raw_os_error().is_some() {
        return e;
    }
    let text = e.to_string();
    match text.rfind(" at path \"") {
        Some(i) => std::io::Error::new(e.kind(), text[..i].to_string()),
        None => e,
    }
}

/// Error of [`write_atomic`]: the caller's own error, or an I/O error.
#[derive(Debug)]
pub enum AtomicError<E> {
    /// `fill` failed.
    Fill(E),
    /// Making, writing, fsyncing or renaming the temporary file failed, or fsyncing the
    /// folder after the rename.
    Io(std::io::Error),
}

/// Writes bytes to `path` atomically and durably ([`write_atomic`]).
pub fn write_bytes_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_atomic(path, |w| w.write_all(bytes)).map_err(|e| match e {
        AtomicError::Fill(e) | AtomicError::Io(e) => e,
    })
}

#[cfg(test)]
mod tests {
    use super::{rename_durably, sync_dir, write_atomic, write_bytes_atomic, AtomicError};
    use std::path::Path;

    /// The names in `dir`, sorted.
    fn entries(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn an_error_names_no_temporary_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("missing").join("a.txt");
        let e = write_bytes_atomic(&p, b"x").unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::NotFound);
        let text = e.to_string();
        assert!(text.contains("No such file or directory"), "{text}");
        assert!(
            !text.contains(".twr-") && !text.contains("missing"),
            "{text}"
        );
        // Renaming onto a folder fails in the rename, after the temporary file exists.
        let folder = dir.path().join("folder");
        std::fs::create_dir_all(folder.join("inside")).unwrap();
        let text = write_bytes_atomic(&folder, b"x").unwrap_err().to_string();
        assert!(!text.contains(".twr-"), "{text}");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn failed_fill_leaves_the_old_file_and_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.txt");
        std::fs::write(&p, "old").unwrap();
        let r = write_atomic(&p, |w| {
            w.write_all(b"partial").unwrap();
            Err("boom")
        });
        assert!(matches!(r, Err(AtomicError::Fill("boom"))));
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "old");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        write_bytes_atomic(&p, b"new").unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "new");
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(&p).unwrap().permissions().mode() & 0o777;
            assert_eq!(mode, 0o644);
        }
    }

    #[test]
    fn a_written_file_is_in_place_whole_and_alone() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("big.bin");
        // Larger than the 1 MiB buffer: the flush and the fsync are what put it there.
        let bytes: Vec<u8> = (0..3_000_017u32).map(|i| (i % 251) as u8).collect();
        write_bytes_atomic(&p, &bytes).unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), bytes);
        assert_eq!(entries(dir.path()), ["big.bin"]);
        // A bare name writes in the current folder's terms (its folder is `.`).
        assert_eq!(super::folder_of(Path::new("x.csv")), Path::new("."));
        assert_eq!(super::folder_of(&p), dir.path());
    }

    #[test]
    fn a_staged_file_replaces_the_old_one_durably() {
        let dir = tempfile::tempdir().unwrap();
        let (staged, dest) = (dir.path().join(".staged"), dir.path().join("state.json"));
        std::fs::write(&dest, "old").unwrap();
        std::fs::write(&staged, "new").unwrap();
        rename_durably(&staged, &dest).unwrap();
        assert_eq!(std::fs::read_to_string(&dest).unwrap(), "new");
        assert_eq!(entries(dir.path()), ["state.json"]);
    }

    #[test]
    fn a_staged_folder_moves_into_place_across_folders() {
        let dir = tempfile::tempdir().unwrap();
        let stage = dir.path().join("stage");
        let staged = stage.join("step-0003");
        std::fs::create_dir_all(&staged).unwrap();
        write_bytes_atomic(&staged.join("drive.csv"), b"time [s],a\n0,1\n").unwrap();
        let dest = dir.path().join("steps").join("0003");
        std::fs::create_dir_all(dest.parent().unwrap()).unwrap();
        rename_durably(&staged, &dest).unwrap();
        assert_eq!(entries(&dest), ["drive.csv"]);
        assert_eq!(
            std::fs::read_to_string(dest.join("drive.csv")).unwrap(),
            "time [s],a\n0,1\n"
        );
        assert!(entries(&stage).is_empty());
    }

    #[test]
    fn a_failing_rename_leaves_the_old_file_and_the_staged_one() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("summary.json");
        std::fs::write(&dest, "old").unwrap();
        // A folder cannot replace a file: the rename itself fails.
        let staged = dir.path().join("staged");
        std::fs::create_dir(&staged).unwrap();
        let e = rename_durably(&staged, &dest).unwrap_err();
        assert_ne!(e.kind(), std::io::ErrorKind::NotFound, "{e}");
        assert_eq!(std::fs::read_to_string(&dest).unwrap(), "old");
        assert!(staged.is_dir());
        // Nothing staged: refused before the rename, with the OS error's kind.
        let e = rename_durably(&dir.path().join("absent"), &dest).unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::NotFound);
        assert_eq!(std::fs::read_to_string(&dest).unwrap(), "old");
    }

    #[test]
    fn a_folder_syncs_and_a_missing_one_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        sync_dir(dir.path()).unwrap();
        #[cfg(unix)]
        {
            let e = sync_dir(&dir.path().join("absent")).unwrap_err();
            assert_eq!(e.kind(), std::io::ErrorKind::NotFound);
        }
    }
}

//! Atomic file writes: write beside the target, then rename over it.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

/// Writes `path` atomically: `fill` writes into a temporary file in the same folder,
/// which is flushed, synced and renamed onto `path` only if `fill` succeeds. On any
/// error the temporary file is removed and `path` is untouched.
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
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let tmp = tempfile::Builder::new()
        .prefix(".twr-")
        .suffix(".tmp")
        .tempfile_in(dir)
        .map_err(|e| AtomicError::Io(without_path(e)))?;
    let (file, tmp_path) = tmp.into_parts();
    // Dropping `tmp_path` on an error below removes the temporary file.
    let mut w = BufWriter::with_capacity(1 << 20, file);
    fill(&mut w).map_err(AtomicError::Fill)?;
    w.flush().map_err(AtomicError::Io)?;
    let file = w
        .into_inner()
        .map_err(|e| AtomicError::Io(e.into_error()))?;
    // Temporary files are created private (0600); a result file is an ordinary
    // file, readable like any other the user writes.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        file.set_permissions(std::fs::Permissions::from_mode(0o644))
            .map_err(AtomicError::Io)?;
    }
    file.sync_all().map_err(AtomicError::Io)?;
    drop(file);
    tmp_path
        .persist(path)
        .map_err(|e| AtomicError::Io(without_path(e.error)))?;
    Ok(())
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
    Fill(E),
    Io(std::io::Error),
}

/// Writes bytes to `path` atomically.
pub fn write_bytes_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_atomic(path, |w| w.write_all(bytes)).map_err(|e| match e {
        AtomicError::Fill(e) | AtomicError::Io(e) => e,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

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
}

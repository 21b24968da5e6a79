//! Atomic file writes: write beside the target, then rename over it.

use std::io::Write;
use std::path::Path;

/// Writes `path` atomically: `fill` writes into a temporary file in the same folder,
/// which is flushed, synced and renamed onto `path` only if `fill` succeeds. On any
/// error the temporary file is removed and `path` is untouched.
pub fn write_atomic<E>(
    path: &Path,
    fill: impl FnOnce(&mut dyn Write) -> Result<(), E>,
) -> Result<(), AtomicError<E>> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let mut tmp = tempfile::Builder::new()
        .prefix(".twr-")
        .suffix(".tmp")
        .tempfile_in(dir)
        .map_err(AtomicError::Io)?;
    {
        let mut w = std::io::BufWriter::new(tmp.as_file_mut());
        fill(&mut w).map_err(AtomicError::Fill)?;
        w.flush().map_err(AtomicError::Io)?;
    }
    // Temporary files are created private (0600); a result file is an ordinary
    // file, readable like any other the user writes.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        tmp.as_file()
            .set_permissions(std::fs::Permissions::from_mode(0o644))
            .map_err(AtomicError::Io)?;
    }
    tmp.as_file().sync_all().map_err(AtomicError::Io)?;
    tmp.persist(path).map_err(|e| AtomicError::Io(e.error))?;
    Ok(())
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

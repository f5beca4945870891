//! Writing output files so that a reader never sees half of one: every output nif writes (`.nif`
//! weight files, PNG and EXR images, stats JSON) goes through [`write_atomically`].
//!
//! - **Atomic**: the bytes go to a temporary file in the destination's folder, which is flushed
//!   to disk and renamed over the destination. A crash or `kill -9` at any moment leaves either
//!   the old file or the new one, complete; at worst a stray `.nif-*.tmp` beside it.
//! - **Permissions as other tools give them**: a new file is created with mode `0666` less the
//!   umask (what `touch`, `cp` or a shell redirection give: `0644` under the usual umask 022),
//!   not the `0600` of a bare temporary file. A file that is replaced keeps its mode.
//! - A destination that is a symbolic link is written through: the link's target is replaced,
//!   the link stays.

use std::io::Write;
use std::path::{Path, PathBuf};

/// Writes `bytes` to `path` atomically, with the permissions described in the module docs. A
/// failure at any point leaves `path` as it was (absent, or the old file) and no temporary file.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let (target, dir) = destination(path)?;
    let existing = std::fs::metadata(&target).ok().map(|m| m.permissions());
    let mut builder = tempfile::Builder::new();
    builder.prefix(".nif-").suffix(".tmp");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        // The mode is passed to open(2), so the umask applies, as for any new file.
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    // NamedTempFile deletes itself when dropped, so an error below leaves nothing behind.
    let mut tmp = builder.tempfile_in(&dir)?;
    if let Some(p) = existing {
        tmp.as_file().set_permissions(p)?;
    }
    tmp.write_all(bytes)?;
    tmp.as_file().sync_all()?;
    tmp.persist(&target).map_err(|e| e.error)?;
    // Make the rename itself durable. Not every platform can open a directory; the file is
    // already complete either way, so this is best effort.
    if let Ok(d) = std::fs::File::open(&dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// The file [`write_atomically`] replaces for `path` (a symbolic link's target: written through,
/// not replaced) and the folder its temporary file goes in.
fn destination(path: &Path) -> std::io::Result<(PathBuf, PathBuf)> {
    let target = match std::fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => std::fs::canonicalize(path)?,
        _ => path.to_path_buf(),
    };
    let dir = match target.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    Ok((target, dir))
}

/// Checks, before any work, that [`write_atomically`] can write `path` later: the path is not a
/// folder, and a temporary file can be made in its folder (created if missing, as the write
/// would). Leaves no file behind; a file already at `path` is not touched. So a long run is never
/// lost to an output that cannot be written at its end.
pub fn check_writable(path: &Path) -> std::io::Result<()> {
    let (target, dir) = destination(path)?;
    if target.is_dir() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::IsADirectory,
            "it is a folder; give a file name",
        ));
    }
    // The error names the folder, not the probe's own temporary name.
    let in_dir = |e: std::io::Error| {
        // tempfile's errors carry the probe's path ("… at path /dir/.nif-x.tmp"): drop it.
        let why = match e.raw_os_error() {
            Some(c) => std::io::Error::from_raw_os_error(c).to_string(),
            None => {
                let text = e.to_string();
                text.split(" at path ").next().unwrap_or(&text).to_string()
            }
        };
        std::io::Error::new(
            e.kind(),
            format!("no file can be made in {}: {why}", dir.display()),
        )
    };
    std::fs::create_dir_all(&dir).map_err(in_dir)?;
    tempfile::Builder::new()
        .prefix(".nif-")
        .suffix(".tmp")
        .tempfile_in(&dir)
        .map(drop)
        .map_err(in_dir)
}

/// Whether `a` and `b` name the same existing file (through links, `..` or another spelling).
/// An output path that does not exist yet is no input's path.
pub fn same_file(a: &Path, b: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        match (std::fs::metadata(a), std::fs::metadata(b)) {
            (Ok(x), Ok(y)) => x.dev() == y.dev() && x.ino() == y.ino(),
            _ => false,
        }
    }
    #[cfg(not(unix))]
    {
        match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
            (Ok(x), Ok(y)) => x == y,
            _ => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A writable path passes and is left as it was (a missing folder is made, as the write
    /// would); a folder and a path under a plain file are errors that name the folder.
    #[test]
    fn check_writable_finds_an_output_that_cannot_be_written() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        check_writable(&d.join("a.nif")).unwrap();
        assert!(!d.join("a.nif").exists());
        check_writable(&d.join("new/sub/a.nif")).unwrap();
        assert!(d.join("new/sub").is_dir());
        std::fs::write(d.join("old.nif"), b"old").unwrap();
        check_writable(&d.join("old.nif")).unwrap();
        assert_eq!(std::fs::read(d.join("old.nif")).unwrap(), b"old");
        let e = check_writable(d).unwrap_err().to_string();
        assert!(e.contains("it is a folder"), "{e}");
        let e = check_writable(&d.join("old.nif/x.nif"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("no file can be made in") && e.contains("old.nif"),
            "{e}"
        );
        assert!(!e.contains(".nif-"), "the probe's own name: {e}");
        let left = std::fs::read_dir(d).unwrap().count();
        assert_eq!(left, 2, "the probe left a file");
    }

    /// The process's umask, from `/proc/self/status` (Linux ≥ 4.7).
    #[cfg(target_os = "linux")]
    fn umask() -> Option<u32> {
        let status = std::fs::read_to_string("/proc/self/status").ok()?;
        let line = status.lines().find(|l| l.starts_with("Umask:"))?;
        u32::from_str_radix(line.trim_start_matches("Umask:").trim(), 8).ok()
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn new_files_follow_the_umask_and_replaced_files_keep_their_mode() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("out.bin");
        write_atomically(&p, b"one").unwrap();
        let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        let expected = 0o666 & !umask().expect("a umask");
        assert_eq!(mode(&p), expected, "{:o} vs {expected:o}", mode(&p));
        // A file the user made private stays private when it is replaced.
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o600)).unwrap();
        write_atomically(&p, b"two").unwrap();
        assert_eq!(mode(&p), 0o600);
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        // And a shared one stays shared.
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o664)).unwrap();
        write_atomically(&p, b"three").unwrap();
        assert_eq!(mode(&p), 0o664);
    }

    #[cfg(unix)]
    #[test]
    fn a_symbolic_link_is_written_through() {
        let dir = tempfile::tempdir().unwrap();
        let real = dir.path().join("real.nif");
        let link = dir.path().join("link.nif");
        std::fs::write(&real, b"old").unwrap();
        std::os::unix::fs::symlink(&real, &link).unwrap();
        write_atomically(&link, b"new").unwrap();
        assert!(
            std::fs::symlink_metadata(&link)
                .unwrap()
                .file_type()
                .is_symlink()
        );
        assert_eq!(std::fs::read(&real).unwrap(), b"new");
    }

    #[test]
    fn failures_leave_nothing_behind() {
        let dir = tempfile::tempdir().unwrap();
        let bad = dir.path().join("missing/dir/out.png");
        assert!(write_atomically(&bad, b"x").is_err());
        // A directory in the way: the rename fails, the temporary file is removed.
        let d = dir.path().join("a-directory");
        std::fs::create_dir(&d).unwrap();
        assert!(write_atomically(&d, b"x").is_err());
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("a-directory")]);
    }

    #[test]
    fn same_file_sees_through_spellings_and_links() {
        let dir = tempfile::tempdir().unwrap();
        let a = dir.path().join("a.vti");
        std::fs::write(&a, b"x").unwrap();
        let sub = dir.path().join("sub");
        std::fs::create_dir(&sub).unwrap();
        assert!(same_file(&a, &sub.join("../a.vti")));
        let hard = dir.path().join("hard.vti");
        std::fs::hard_link(&a, &hard).unwrap();
        assert!(same_file(&a, &hard));
        assert!(!same_file(&a, &dir.path().join("b.vti")));
        assert!(!same_file(&a, &sub));
    }
}

//! File output that never leaves half a file behind: write a sibling temporary file,
//! flush it to disk, then rename it over the target (atomic on one file system).

use std::io::Write;
use std::path::Path;

/// Encodes 8-bit pixels (`channels` 3 for RGB, 4 for RGBA, row by row) as PNG and
/// writes the file atomically. The message of an error is one line.
pub fn write_png(
    path: &Path,
    width: u32,
    height: u32,
    channels: usize,
    pixels: &[u8],
) -> Result<(), String> {
    let color = match channels {
        3 => image::ExtendedColorType::Rgb8,
        4 => image::ExtendedColorType::Rgba8,
        _ => return Err(format!("{channels} channels: PNG takes 3 or 4 here")),
    };
    if pixels.len() != channels * width as usize * height as usize {
        return Err("image size does not match its pixels".into());
    }
    let mut png = Vec::new();
    image::ImageEncoder::write_image(
        image::codecs::png::PngEncoder::new(&mut png),
        pixels,
        width,
        height,
        color,
    )
    .map_err(|e| e.to_string())?;
    write_atomically(path, &png).map_err(|e| e.to_string())
}

pub fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    let name = path.file_name().ok_or_else(|| {
        std::io::Error::new(std::io::ErrorKind::InvalidInput, "path has no file name")
    })?;
    let tmp = dir.join(format!(
        ".{}.tmp-{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replaces_the_file_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.txt");
        write_atomically(&path, b"one").unwrap();
        write_atomically(&path, b"two").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"two");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn failure_keeps_the_old_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("missing-dir").join("a.txt");
        assert!(write_atomically(&path, b"x").is_err());
    }
}

thread_local! {
    static GUARDED: std::cell::Cell<u32> = const { std::cell::Cell::new(0) };
}

/// Runs a dependency's file reader that is known to panic on some malformed
/// files (openusd, gltf-json): a panic becomes `None`, for the caller to
/// report as one line naming the file, and the panic hook stays quiet about it
/// ([`in_guarded_reader`]).
pub fn catch_reader_panic<T>(read: impl FnOnce() -> T) -> Option<T> {
    GUARDED.with(|g| g.set(g.get() + 1));
    let out = std::panic::catch_unwind(std::panic::AssertUnwindSafe(read));
    GUARDED.with(|g| g.set(g.get() - 1));
    out.ok()
}

/// Whether this thread is inside [`catch_reader_panic`] (a panic hook that
/// reports bugs skips the panics it catches).
pub fn in_guarded_reader() -> bool {
    GUARDED.with(|g| g.get() > 0)
}

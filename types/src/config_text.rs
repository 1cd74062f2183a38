//! Reading a config file's text with a bound on its size, and bounding how much of a
//! config's own text an error repeats: a config comes from outside and may be anything
//! (`/dev/zero`, a file with a 100 MB line).

use anyhow::{Context, Result, ensure};
use std::io::Read;
use std::path::Path;

/// The largest config file read (bytes): configs are small TOML files.
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;
/// The most characters of a config's own text that an error message repeats.
pub const MAX_QUOTED_CHARS: usize = 2_000;

/// The text of the config file `path` (`what` names it in errors): an error for a file
/// that cannot be read, is not UTF-8 or is larger than [`MAX_CONFIG_BYTES`].
pub fn read_config_text(path: &Path, what: &str) -> Result<String> {
    let shown = path.display();
    let file = std::fs::File::open(path).with_context(|| format!("cannot read {what} {shown}"))?;
    let mut bytes = Vec::new();
    file.take(MAX_CONFIG_BYTES + 1)
        .read_to_end(&mut bytes)
        .with_context(|| format!("cannot read {what} {shown}"))?;
    ensure!(
        bytes.len() as u64 <= MAX_CONFIG_BYTES,
        "{what} {shown} is larger than {} KiB: a config is a small TOML file; check that \
         the path names one",
        MAX_CONFIG_BYTES / 1024
    );
    String::from_utf8(bytes).with_context(|| format!("{what} {shown} is not UTF-8 text"))
}

/// `message` cut to its first [`MAX_QUOTED_CHARS`] characters, saying how much was cut.
pub fn bounded(message: &str) -> String {
    match message.char_indices().nth(MAX_QUOTED_CHARS) {
        None => message.to_string(),
        Some((end, _)) => format!(
            "{}... ({} more characters not shown)",
            &message[..end],
            message[end..].chars().count()
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn big_and_endless_files_are_refused_and_long_messages_cut() {
        let error = read_config_text(Path::new("/dev/zero"), "config").unwrap_err();
        assert!(
            format!("{error:#}").contains("larger than 1024 KiB"),
            "{error:#}"
        );
        let dir = std::env::temp_dir().join(format!("unload-config-text-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let small = dir.join("small.toml");
        std::fs::write(&small, "a = 1\n").unwrap();
        assert_eq!(read_config_text(&small, "config").unwrap(), "a = 1\n");
        let binary = dir.join("binary.toml");
        std::fs::write(&binary, [0xff, 0xfe]).unwrap();
        let error = read_config_text(&binary, "config").unwrap_err();
        assert!(format!("{error:#}").contains("not UTF-8"), "{error:#}");
        let long = "x".repeat(MAX_QUOTED_CHARS + 10);
        let cut = bounded(&long);
        assert!(cut.len() < MAX_QUOTED_CHARS + 60, "{}", cut.len());
        assert!(cut.ends_with("(10 more characters not shown)"), "{cut}");
        assert_eq!(bounded("short"), "short");
        std::fs::remove_dir_all(&dir).ok();
    }
}

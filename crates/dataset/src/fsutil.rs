//! Reading and writing whole files with this crate's errors.

use std::fs;
use std::path::Path;

use crate::error::{Error, ErrorKind, Result};

/// Reads a UTF-8 text file; a missing file is [`ErrorKind::MissingFile`], invalid UTF-8 is
/// reported at its line.
pub(crate) fn read_text(path: &Path) -> Result<String> {
    let bytes = fs::read(path).map_err(|e| Error::io(path, e))?;
    String::from_utf8(bytes).map_err(|e| {
        let valid = &e.as_bytes()[..e.utf8_error().valid_up_to()];
        let line = 1 + valid.iter().filter(|&&b| b == b'\n').count();
        Error::at_line(
            path,
            line,
            ErrorKind::Invalid("not valid UTF-8".to_string()),
        )
    })
}

/// Writes a file, creating its parent directories.
pub(crate) fn write_file(path: &Path, contents: &[u8]) -> Result<()> {
    if let Some(parent) = path.parent() {
        fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
    }
    fs::write(path, contents).map_err(|e| Error::io(path, e))
}

/// The lines of a text file, 1-based, without their `\n` or `\r\n`; trailing empty lines
/// (a final newline, or blank lines an editor left at the end) are dropped.
pub(crate) fn lines(text: &str) -> Vec<(usize, &str)> {
    let mut lines: Vec<(usize, &str)> = text
        .split('\n')
        .enumerate()
        .map(|(i, line)| (i + 1, line.strip_suffix('\r').unwrap_or(line)))
        .collect();
    while lines.last().is_some_and(|(_, line)| line.is_empty()) {
        lines.pop();
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_accept_crlf_and_drop_trailing_empty_lines() {
        assert_eq!(lines("a\r\nb\n\n"), vec![(1, "a"), (2, "b")]);
        assert_eq!(lines("a\n\nb"), vec![(1, "a"), (2, ""), (3, "b")]);
        assert!(lines("").is_empty());
    }

    #[test]
    fn invalid_utf8_names_the_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.csv");
        fs::write(&path, b"ok\n\xff\n").unwrap();
        let msg = read_text(&path).unwrap_err().to_string();
        assert!(msg.contains("x.csv:2: not valid UTF-8"), "{msg}");
    }
}

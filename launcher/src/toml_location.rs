//! Where in a TOML file the key is that a config error names: the training config is
//! merged over its preset before it is read, so the reader's own errors carry the key's
//! path (`in \`learner.batch_size\``) but no line.

/// The line (1-based) of `text` that sets the key `message` names, and the key's full
/// dotted path; None when the message names no key or `text` does not set it (a key of
/// the preset the file extends).
pub fn locate(text: &str, message: &str) -> Option<(usize, String)> {
    // Nested readers each add their part of the path, innermost first.
    let mut parts: Vec<&str> = message
        .split("in `")
        .skip(1)
        .filter_map(|rest| rest.split('`').next())
        .collect();
    parts.reverse();
    if let Some(field) = message
        .split_once("unknown field `")
        .and_then(|(_, rest)| rest.split('`').next())
    {
        parts.push(field);
    }
    let path = parts.join(".");
    if path.is_empty() {
        return None;
    }
    line_of(text, &path).map(|line| (line, path))
}

/// The line that sets `path` (a `key = value` under its table, or the table's header).
fn line_of(text: &str, path: &str) -> Option<usize> {
    let mut table = String::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or_default().trim();
        if let Some(header) = line.strip_prefix('[').and_then(|h| h.strip_suffix(']')) {
            table = header
                .trim_matches(|c| c == '[' || c == ']')
                .trim()
                .to_string();
            if table == path {
                return Some(i + 1);
            }
        } else if let Some((key, _)) = line.split_once('=') {
            let key = key.trim();
            let full = match table.is_empty() {
                true => key.to_string(),
                false => format!("{table}.{key}"),
            };
            if full == path {
                return Some(i + 1);
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::locate;

    const TEXT: &str = "extends = \"quick\"\n\n[learner]\nbatch_size = \"x\" # a string\n\n\
                        [replay.service]\nsnapshot_period_s = 5\n";

    #[test]
    fn a_nested_key_and_an_unknown_field_are_found_on_their_lines() {
        let nested =
            "replay config: invalid type\nin `service.snapshot_period_s`\n (see)\nin `replay`";
        assert_eq!(
            locate(TEXT, nested),
            Some((7, "replay.service.snapshot_period_s".into()))
        );
        let unknown =
            "unknown field `snapshot_period_s`, expected one of `a`\nin `service`\nin `replay`";
        assert_eq!(
            locate(TEXT, unknown),
            Some((7, "replay.service.snapshot_period_s".into()))
        );
        let top = "invalid type: string \"x\", expected usize\nin `learner.batch_size`";
        assert_eq!(locate(TEXT, top), Some((4, "learner.batch_size".into())));
    }

    #[test]
    fn a_key_the_file_does_not_set_has_no_line() {
        assert_eq!(locate(TEXT, "bad value\nin `learner.gamma`"), None);
        assert_eq!(locate(TEXT, "no key here"), None);
    }
}

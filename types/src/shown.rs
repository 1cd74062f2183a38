//! [`Shown`]: a string from the command line or a peer, fit for one log line.

use std::fmt;

/// A string from the command line or a peer, shown quoted with its control characters
/// escaped (so it cannot forge a log line) and cut to 80 characters.
pub struct Shown<'a>(pub &'a str);

impl fmt::Display for Shown<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let cut: String = self.0.chars().take(80).collect();
        let more = if cut.len() < self.0.len() { "..." } else { "" };
        write!(f, "{cut:?}{more}")
    }
}

#[cfg(test)]
mod tests {
    use super::Shown;

    #[test]
    fn control_characters_are_escaped_and_long_text_cut() {
        let forged = "x\nmetrics on http://6.6.6.6:666/metrics";
        let shown = Shown(forged).to_string();
        assert!(!shown.contains('\n'), "{shown}");
        assert!(shown.contains("\\n"), "{shown}");
        let long = "a".repeat(500);
        assert!(Shown(&long).to_string().len() < 100);
    }
}

//! Echoing user input in error messages without echoing all of it: a megabyte prompt or a
//! name the size of a request frame is cut to its start and its length.

use std::borrow::Cow;

/// The most characters of an input an error message quotes.
pub const EXCERPT_CHARS: usize = 80;

/// `text` itself when it has at most [`EXCERPT_CHARS`] characters, else its first ones,
/// an ellipsis and its full length in bytes.
pub fn excerpt(text: &str) -> Cow<'_, str> {
    match text.char_indices().nth(EXCERPT_CHARS) {
        None => Cow::Borrowed(text),
        Some((cut, _)) => Cow::Owned(format!("{}... ({} bytes)", &text[..cut], text.len())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_text_is_quoted_whole_and_long_text_is_cut_on_a_character() {
        assert_eq!(excerpt("lift the cube"), "lift the cube");
        let exact = "x".repeat(EXCERPT_CHARS);
        assert_eq!(excerpt(&exact), exact.as_str());
        // Multi-byte characters: the cut falls between characters, never inside one.
        let long = "é".repeat(1_000_000);
        let cut = excerpt(&long);
        assert!(cut.starts_with(&"é".repeat(EXCERPT_CHARS)));
        assert!(cut.ends_with("... (2000000 bytes)"), "{cut}");
        assert!(cut.len() < 300);
    }
}

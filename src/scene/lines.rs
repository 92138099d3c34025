//! Line numbers for error messages.

/// The 1-based line holding byte `offset` of `text` (the last line when `offset` is past the end).
pub(crate) fn line_of_offset(text: &str, offset: usize) -> usize {
    let end = offset.min(text.len());
    text.as_bytes()[..end].iter().filter(|&&b| b == b'\n').count() + 1
}

/// Checks that `bytes` are UTF-8, else says on which 1-based line the first bad byte is.
pub(crate) fn utf8(bytes: Vec<u8>) -> Result<String, (usize, String)> {
    String::from_utf8(bytes).map_err(|e| {
        let at = e.utf8_error().valid_up_to();
        let line = e.as_bytes()[..at].iter().filter(|&&b| b == b'\n').count() + 1;
        (line, "the file is not valid UTF-8 text".to_string())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offsets_map_to_lines() {
        let text = "a\nbc\n\nd";
        assert_eq!(line_of_offset(text, 0), 1);
        assert_eq!(line_of_offset(text, 2), 2);
        assert_eq!(line_of_offset(text, 5), 3);
        assert_eq!(line_of_offset(text, 6), 4);
        assert_eq!(line_of_offset(text, 100), 4);
    }

    #[test]
    fn bad_utf8_names_its_line() {
        assert_eq!(utf8(b"ok\n\xff".to_vec()).unwrap_err().0, 2);
    }
}

//! Byte offsets (the compiler's spans) to LSP positions and back.
//!
//! LSP positions are a 0-based line and a character offset counted in UTF-16 code units (the
//! protocol's default encoding, the only one every client supports). Lines end at `\n`; a `\r`
//! before it belongs to the line, as in the compiler's own line numbers.

use evwm_compiler::Span;
use lsp_types::{Position, Range};

#[derive(Clone, Debug)]
pub struct LineIndex {
    /// Byte offset of the start of every line.
    starts: Vec<usize>,
}

impl LineIndex {
    pub fn new(text: &str) -> LineIndex {
        let mut starts = vec![0];
        starts.extend(
            text.bytes()
                .enumerate()
                .filter(|&(_, b)| b == b'\n')
                .map(|(i, _)| i + 1),
        );
        LineIndex { starts }
    }

    /// The position of a byte offset (clamped to the text, moved back to a char boundary).
    pub fn position(&self, text: &str, offset: usize) -> Position {
        let mut offset = offset.min(text.len());
        while !text.is_char_boundary(offset) {
            offset -= 1;
        }
        let line = self.starts.partition_point(|&s| s <= offset) - 1;
        let start = self.starts[line];
        let character: usize = text[start..offset].chars().map(char::len_utf16).sum();
        Position::new(line as u32, character as u32)
    }

    pub fn range(&self, text: &str, span: Span) -> Range {
        Range::new(
            self.position(text, span.start as usize),
            self.position(text, span.end as usize),
        )
    }

    /// The byte offset of a position. A character past the end of its line means the end of
    /// the line (before its `\n`), a line past the end the end of the text, as the protocol
    /// asks; a position inside a surrogate pair moves to the start of the character.
    pub fn offset(&self, text: &str, pos: Position) -> usize {
        let Some(&start) = self.starts.get(pos.line as usize) else {
            return text.len();
        };
        let end = self
            .starts
            .get(pos.line as usize + 1)
            .map(|&e| e - 1)
            .unwrap_or(text.len());
        let mut units = 0usize;
        for (i, c) in text[start..end].char_indices() {
            if units >= pos.character as usize {
                return start + i;
            }
            units += c.len_utf16();
            if units > pos.character as usize {
                return start + i;
            }
        }
        end
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utf16_columns() {
        let text = "ab\nx😀y\r\nz";
        let li = LineIndex::new(text);
        assert_eq!(li.position(text, 0), Position::new(0, 0));
        assert_eq!(li.position(text, 3), Position::new(1, 0));
        // '😀' is 4 bytes and 2 UTF-16 units.
        let y = text.find('y').unwrap();
        assert_eq!(li.position(text, y), Position::new(1, 3));
        assert_eq!(li.offset(text, Position::new(1, 3)), y);
        // Inside the surrogate pair: the start of the emoji.
        assert_eq!(li.offset(text, Position::new(1, 2)), 4);
        // Past the end of a line: its end (the `\r` belongs to the line).
        assert_eq!(li.offset(text, Position::new(0, 99)), 2);
        assert_eq!(li.offset(text, Position::new(9, 0)), text.len());
        let z = text.find('z').unwrap();
        assert_eq!(li.position(text, z), Position::new(2, 0));
        for off in 0..=text.len() {
            if text.is_char_boundary(off) {
                assert_eq!(li.offset(text, li.position(text, off)), off, "{off}");
            }
        }
    }
}

//! Renders the report document as GitHub-flavoured Markdown.

use super::document::{Block, Document, Table};
use super::format::md_cell;

/// A Markdown pipe table; bold cells are wrapped in `**`.
pub fn table(t: &Table) -> String {
    let mut out = String::new();
    out.push('|');
    for h in &t.header {
        out.push(' ');
        out.push_str(&md_cell(h));
        out.push_str(" |");
    }
    out.push('\n');
    out.push('|');
    for _ in &t.header {
        out.push_str("---|");
    }
    out.push('\n');
    for row in &t.rows {
        out.push('|');
        for cell in row {
            out.push(' ');
            let text = md_cell(&cell.text);
            if cell.bold && !text.is_empty() {
                out.push_str("**");
                out.push_str(&text);
                out.push_str("**");
            } else {
                out.push_str(&text);
            }
            out.push_str(" |");
        }
        out.push('\n');
    }
    out
}

/// The whole document.
pub fn render(doc: &Document) -> String {
    let mut out = format!("# {}\n", doc.title);
    for block in &doc.blocks {
        out.push('\n');
        match block {
            Block::Heading(level, text) => {
                out.push_str(&"#".repeat((*level).clamp(1, 6)));
                out.push(' ');
                out.push_str(text);
                out.push('\n');
            }
            Block::Paragraph(text) => {
                out.push_str(text);
                out.push('\n');
            }
            Block::Bullets(items) => {
                for item in items {
                    out.push_str("- ");
                    out.push_str(item);
                    out.push('\n');
                }
            }
            Block::Table(t) => out.push_str(&table(t)),
            Block::Figure(f) => {
                out.push_str(&format!(
                    "![{}]({})\n\n*{}* ([PNG]({}), [data]({}))\n",
                    f.caption, f.svg_path, f.caption, f.png_path, f.data_path
                ));
            }
            Block::Code { language, text } => {
                out.push_str("```");
                out.push_str(language);
                out.push('\n');
                out.push_str(text);
                if !text.ends_with('\n') {
                    out.push('\n');
                }
                out.push_str("```\n");
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::document::Cell;

    #[test]
    fn table_has_header_separator_and_bold() {
        let t = Table {
            header: vec!["a".into(), "b".into()],
            rows: vec![vec![Cell::plain("1"), Cell::bold_if("2", true)]],
            group_starts: vec![0],
        };
        assert_eq!(table(&t), "| a | b |\n|---|---|\n| 1 | **2** |\n");
    }
}

//! A small document model shared by `report.md` and `report.html`, so both carry the same content.

/// One table cell; `bold` marks a best value.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    pub text: String,
    pub bold: bool,
}

impl Cell {
    pub fn plain(text: impl Into<String>) -> Self {
        Cell {
            text: text.into(),
            bold: false,
        }
    }

    pub fn bold_if(text: impl Into<String>, bold: bool) -> Self {
        Cell {
            text: text.into(),
            bold,
        }
    }
}

/// A table with a header row; `group_starts` lists the row indices that begin a new group
/// (a scenario), drawn as a separator in HTML.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Table {
    pub header: Vec<String>,
    pub rows: Vec<Vec<Cell>>,
    pub group_starts: Vec<usize>,
}

/// A figure as it appears in the report: its caption, the SVG path relative to the report
/// directory, and the SVG text (inlined in the HTML).
#[derive(Debug, Clone, PartialEq)]
pub struct FigureRef {
    pub caption: String,
    pub svg_path: String,
    pub png_path: String,
    pub data_path: String,
    pub svg: String,
}

/// A block of the report.
#[derive(Debug, Clone, PartialEq)]
pub enum Block {
    Heading(usize, String),
    Paragraph(String),
    Bullets(Vec<String>),
    Table(Table),
    Figure(FigureRef),
    Code { language: String, text: String },
}

/// The report: a title and blocks in order.
#[derive(Debug, Clone, PartialEq)]
pub struct Document {
    pub title: String,
    pub blocks: Vec<Block>,
}

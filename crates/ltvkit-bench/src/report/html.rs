//! Renders the report document as one self-contained HTML page: inline CSS, tables as HTML,
//! SVG figures inlined, no scripts and no network references.

use super::document::{Block, Document, Table};
use super::format::html as esc;

const STYLE: &str = "body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;\
color:#222;line-height:1.45}\
table{border-collapse:collapse;margin:1em 0;font-size:0.9em}\
th,td{border:1px solid #bbb;padding:0.25em 0.6em;text-align:left}\
th{background:#eee}tr.group td{border-top:2px solid #555}\
td.num{text-align:right;font-variant-numeric:tabular-nums}\
figure{margin:1.5em 0}figure svg{max-width:100%;height:auto}\
figcaption{font-style:italic;font-size:0.9em}\
pre{background:#f6f6f6;padding:0.8em;overflow-x:auto;font-size:0.85em}";

/// An HTML table; bold cells are `<strong>`, numeric-looking cells right-aligned.
pub fn table(t: &Table) -> String {
    let mut out = String::from("<table>\n<thead><tr>");
    for h in &t.header {
        out.push_str(&format!("<th>{}</th>", esc(h)));
    }
    out.push_str("</tr></thead>\n<tbody>\n");
    for (i, row) in t.rows.iter().enumerate() {
        if i > 0 && t.group_starts.contains(&i) {
            out.push_str("<tr class=\"group\">");
        } else {
            out.push_str("<tr>");
        }
        for cell in row {
            let class = if looks_numeric(&cell.text) {
                " class=\"num\""
            } else {
                ""
            };
            let text = esc(&cell.text);
            if cell.bold {
                out.push_str(&format!("<td{class}><strong>{text}</strong></td>"));
            } else {
                out.push_str(&format!("<td{class}>{text}</td>"));
            }
        }
        out.push_str("</tr>\n");
    }
    out.push_str("</tbody>\n</table>\n");
    out
}

fn looks_numeric(text: &str) -> bool {
    !text.is_empty() && text.parse::<f64>().is_ok()
}

/// Drops an XML prolog or doctype so the SVG can sit inside HTML.
fn inline_svg(svg: &str) -> &str {
    match svg.find("<svg") {
        Some(start) => &svg[start..],
        None => svg,
    }
}

/// The whole page.
pub fn render(doc: &Document) -> String {
    let mut out =
        String::from("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n");
    out.push_str(&format!("<title>{}</title>\n", esc(&doc.title)));
    out.push_str(&format!("<style>{STYLE}</style>\n</head>\n<body>\n"));
    out.push_str(&format!("<h1>{}</h1>\n", esc(&doc.title)));
    for block in &doc.blocks {
        match block {
            Block::Heading(level, text) => {
                let level = (*level).clamp(1, 6);
                out.push_str(&format!("<h{level}>{}</h{level}>\n", esc(text)));
            }
            Block::Paragraph(text) => out.push_str(&format!("<p>{}</p>\n", esc(text))),
            Block::Bullets(items) => {
                out.push_str("<ul>\n");
                for item in items {
                    out.push_str(&format!("<li>{}</li>\n", esc(item)));
                }
                out.push_str("</ul>\n");
            }
            Block::Table(t) => out.push_str(&table(t)),
            Block::Figure(f) => {
                out.push_str("<figure>\n");
                out.push_str(inline_svg(&f.svg));
                out.push_str(&format!(
                    "\n<figcaption>{} (files: {}, {}, data: {})</figcaption>\n</figure>\n",
                    esc(&f.caption),
                    esc(&f.svg_path),
                    esc(&f.png_path),
                    esc(&f.data_path)
                ));
            }
            Block::Code { text, .. } => out.push_str(&format!("<pre>{}</pre>\n", esc(text))),
        }
    }
    out.push_str("</body>\n</html>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::document::{Cell, FigureRef};

    #[test]
    fn page_is_self_contained_and_escaped() {
        let doc = Document {
            title: "a < b".into(),
            blocks: vec![
                Block::Table(Table {
                    header: vec!["x".into()],
                    rows: vec![vec![Cell::bold_if("1.0000", true)], vec![Cell::plain("&")]],
                    group_starts: vec![0, 1],
                }),
                Block::Figure(FigureRef {
                    caption: "c".into(),
                    svg_path: "figures/c.svg".into(),
                    png_path: "figures/c.png".into(),
                    data_path: "data/c.csv".into(),
                    svg: "<?xml version=\"1.0\"?>\n<svg></svg>".into(),
                }),
            ],
        };
        let page = render(&doc);
        assert!(page.contains("<title>a &lt; b</title>"));
        assert!(page.contains("<td class=\"num\"><strong>1.0000</strong></td>"));
        assert!(page.contains("<tr class=\"group\"><td>&amp;</td>"));
        assert!(page.contains("<figure>\n<svg></svg>"));
        assert!(!page.contains("<?xml"));
        assert!(!page.contains("<script") && !page.contains("<link"));
    }
}

//! The serde form of a matrix hyperparameter (H, R): a list of rows, `[[1, 0], [0, 1]]`, or the
//! text `"1 0; 0 1"` (rows separated by `;`, entries by spaces or commas), as a command line
//! can give it.

use nalgebra::DMatrix;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

#[derive(Deserialize)]
#[serde(
    untagged,
    expecting = "a list of rows of numbers, or text such as \"1 0; 0 1\""
)]
enum Form {
    Rows(Vec<Vec<f64>>),
    Text(String),
}

/// The matrix of `rows` (each as long as the first), or why not.
fn from_rows(rows: Vec<Vec<f64>>) -> Result<DMatrix<f64>, String> {
    let cols = rows.first().map_or(0, Vec::len);
    if let Some(i) = rows.iter().position(|r| r.len() != cols) {
        return Err(format!(
            "row {i} has {} entries, row 0 has {cols}",
            rows[i].len()
        ));
    }
    let values: Vec<f64> = rows.iter().flatten().copied().collect();
    Ok(DMatrix::from_row_slice(rows.len(), cols, &values))
}

fn parse(text: &str) -> Result<DMatrix<f64>, String> {
    let text = text.trim().trim_start_matches('[').trim_end_matches(']');
    let rows = text
        .split(';')
        .map(|row| {
            row.split(|c: char| c == ',' || c.is_whitespace())
                .filter(|entry| !entry.is_empty())
                .map(|entry| {
                    entry
                        .parse::<f64>()
                        .map_err(|_| format!("`{entry}` is not a number"))
                })
                .collect::<Result<Vec<f64>, String>>()
        })
        .collect::<Result<Vec<_>, String>>()?;
    from_rows(rows)
}

fn rows_of(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    m.row_iter().map(|r| r.iter().copied().collect()).collect()
}

pub fn serialize<S: Serializer>(m: &DMatrix<f64>, s: S) -> Result<S::Ok, S::Error> {
    rows_of(m).serialize(s)
}

pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<DMatrix<f64>, D::Error> {
    match Form::deserialize(d)? {
        Form::Rows(rows) => from_rows(rows),
        Form::Text(text) => parse(&text),
    }
    .map_err(serde::de::Error::custom)
}

/// The same for an optional matrix (`null` for none).
pub mod optional {
    use super::*;

    pub fn serialize<S: Serializer>(m: &Option<DMatrix<f64>>, s: S) -> Result<S::Ok, S::Error> {
        m.as_ref().map(rows_of).serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<DMatrix<f64>>, D::Error> {
        Option::<Form>::deserialize(d)?
            .map(|form| match form {
                Form::Rows(rows) => from_rows(rows),
                Form::Text(text) => parse(&text),
            })
            .transpose()
            .map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Serialize, Deserialize, PartialEq)]
    struct Holder {
        #[serde(with = "super")]
        m: DMatrix<f64>,
    }

    #[test]
    fn rows_and_text_give_the_same_matrix_and_bad_forms_are_named() {
        let expected = DMatrix::from_row_slice(2, 3, &[1.0, 0.0, 2.5, 0.0, 1.0, -1.0]);
        for form in [
            r#"{"m": [[1, 0, 2.5], [0, 1, -1]]}"#,
            r#"{"m": "1 0 2.5; 0 1 -1"}"#,
            r#"{"m": "[1,0,2.5;0,1,-1]"}"#,
        ] {
            let h: Holder = serde_json::from_str(form).unwrap();
            assert_eq!(h.m, expected, "{form}");
            let back: Holder = serde_json::from_str(&serde_json::to_string(&h).unwrap()).unwrap();
            assert_eq!(back, h);
        }
        let ragged = serde_json::from_str::<Holder>(r#"{"m": [[1, 0], [0]]}"#).unwrap_err();
        assert!(
            ragged.to_string().contains("row 1 has 1 entries"),
            "{ragged}"
        );
        let text = serde_json::from_str::<Holder>(r#"{"m": "1 x"}"#).unwrap_err();
        assert!(text.to_string().contains("`x` is not a number"), "{text}");
    }
}

//! Small aligned tables for text output: a header row, then rows of cells,
//! numbers right-aligned and words left-aligned, two spaces between
//! columns, so a person can read figures down a column.

use std::fmt;

/// A table of text cells; a column whose every cell is a number (or `-`,
/// the text for "none") is right-aligned.
#[derive(Debug, Clone, Default)]
pub struct Table {
    headers: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    #[must_use]
    pub fn new<S: Into<String>>(headers: impl IntoIterator<Item = S>) -> Self {
        Self { headers: headers.into_iter().map(Into::into).collect(), rows: Vec::new() }
    }

    /// Adds a row; missing cells print empty, extra ones are kept.
    pub fn row<S: Into<String>>(&mut self, cells: impl IntoIterator<Item = S>) {
        self.rows.push(cells.into_iter().map(Into::into).collect());
    }

    /// The table with every line indented by `indent` spaces.
    #[must_use]
    pub fn indented(&self, indent: usize) -> String {
        let pad = " ".repeat(indent);
        self.to_string().lines().map(|line| format!("{pad}{line}\n")).collect()
    }

    fn columns(&self) -> usize {
        self.rows.iter().map(Vec::len).chain([self.headers.len()]).max().unwrap_or(0)
    }
}

/// Whether a cell reads as a number (or as the "none" dash), so its
/// column lines up on the right.
fn is_numeric(cell: &str) -> bool {
    cell == "-" || cell.trim_end_matches('+').parse::<f64>().is_ok()
}

impl fmt::Display for Table {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let columns = self.columns();
        let cell = |row: &[String], c: usize| row.get(c).map_or("", String::as_str).to_string();
        let right: Vec<bool> = (0..columns)
            .map(|c| {
                let mut cells = self.rows.iter().map(|r| cell(r, c)).filter(|s| !s.is_empty());
                let mut any = false;
                cells.all(|s| {
                    any = true;
                    is_numeric(&s)
                }) && any
            })
            .collect();
        // Numbers line up on their decimal points: each is padded on the
        // right to its column's longest fraction.
        let fraction = |text: &str| text.find('.').map_or(0, |dot| text.len() - dot);
        let fractions: Vec<usize> = (0..columns)
            .map(|c| {
                let most = self.rows.iter().map(|r| fraction(&cell(r, c))).max().unwrap_or(0);
                if right[c] { most } else { 0 }
            })
            .collect();
        let aligned = |row: &[String], c: usize| {
            let text = cell(row, c);
            let pad = fractions[c].saturating_sub(fraction(&text));
            format!("{text}{:pad$}", "")
        };
        let widths: Vec<usize> = (0..columns)
            .map(|c| {
                let header = cell(&self.headers, c).chars().count();
                let cells = self.rows.iter().map(|r| aligned(r, c).chars().count());
                cells.chain([header]).max().unwrap_or(0)
            })
            .collect();
        let line = |row: &[String], header: bool| {
            let cells: Vec<String> = (0..columns)
                .map(|c| {
                    let text = if header { cell(row, c) } else { aligned(row, c) };
                    let width = widths[c];
                    if right[c] { format!("{text:>width$}") } else { format!("{text:<width$}") }
                })
                .collect();
            cells.join("  ").trim_end().to_string()
        };
        writeln!(f, "{}", line(&self.headers, true))?;
        for row in &self.rows {
            writeln!(f, "{}", line(row, false))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_right_words_left() {
        let mut t = Table::new(["behavior", "frames", "speed"]);
        t.row(["run", "943", "3.81"]);
        t.row(["walk", "8429", "-"]);
        t.row(["sneak", "12", "1.5"]);
        assert_eq!(
            t.to_string(),
            "behavior  frames  speed\nrun          943   3.81\nwalk        8429   -\nsneak         12   1.5\n"
        );
        assert_eq!(t.indented(2).lines().next(), Some("  behavior  frames  speed"));
    }

    #[test]
    fn ragged_rows_and_empty_tables() {
        let mut t = Table::new(["a"]);
        t.row(["x", "1"]);
        assert_eq!(t.to_string(), "a\nx  1\n");
        assert_eq!(Table::new(["only"]).to_string(), "only\n");
    }
}

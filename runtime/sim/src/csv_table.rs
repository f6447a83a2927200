//! A CSV read back by its header's column names: `fly`'s flight log and the simulator's traces,
//! as `windmpc identify` and the runs through PX4 read them. Both writers quote nothing (no
//! field holds a comma), so a line splits at its commas; cells are trimmed, and an empty or
//! unparsable number reads as NaN. Blank lines are skipped.
use std::collections::HashMap;
use std::path::Path;

/// The parsed file: its columns by name and its rows.
#[derive(Debug)]
pub struct CsvTable<'a> {
    path: &'a Path,
    columns: HashMap<&'a str, usize>,
    rows: Vec<CsvRow<'a>>,
}

/// One row, and its line in the file (1-based: the header is line 1).
#[derive(Debug)]
pub struct CsvRow<'a> {
    /// The row's line in the file.
    pub line: usize,
    cells: Vec<&'a str>,
}

impl<'a> CsvTable<'a> {
    /// `text` (the contents of `path`, named in errors) split into its header and rows.
    ///
    /// # Errors
    ///
    /// The file is empty (no header).
    pub fn parse(path: &'a Path, text: &'a str) -> anyhow::Result<CsvTable<'a>> {
        let mut lines = text.lines();
        let header = lines.next().filter(|h| !h.trim().is_empty());
        let header = header.ok_or_else(|| anyhow::anyhow!("{}: empty (no header line)", path.display()))?;
        let columns = header.split(',').map(str::trim).enumerate().map(|(i, h)| (h, i)).collect();
        let rows = lines
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty())
            .map(|(n, l)| CsvRow { line: n + 2, cells: l.split(',').map(str::trim).collect() })
            .collect();
        Ok(CsvTable { path, columns, rows })
    }

    /// The column named `name`, if the header has it.
    pub fn optional(&self, name: &str) -> Option<usize> {
        self.columns.get(name).copied()
    }

    /// The column named `name`.
    ///
    /// # Errors
    ///
    /// The header has no such column (the error names the file and the column).
    pub fn column(&self, name: &str) -> anyhow::Result<usize> {
        self.optional(name).ok_or_else(|| anyhow::anyhow!("{}: no column `{name}`", self.path.display()))
    }

    /// The rows, in file order.
    pub fn rows(&self) -> &[CsvRow<'a>] {
        &self.rows
    }
}

impl CsvRow<'_> {
    /// The number in column `i` (NaN: empty, missing or not a number).
    pub fn num(&self, i: usize) -> f64 {
        self.cells.get(i).and_then(|c| c.parse::<f64>().ok()).unwrap_or(f64::NAN)
    }

    /// The text in column `i` (empty when the row is short).
    pub fn text(&self, i: usize) -> &str {
        self.cells.get(i).copied().unwrap_or("")
    }

    /// Column `i` is set (`1` or `true`).
    pub fn flag(&self, i: usize) -> bool {
        matches!(self.text(i), "1" | "true")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_by_name_numbers_flags_and_the_errors_name_file_and_column() {
        let path = Path::new("flight.csv");
        let t = CsvTable::parse(path, "t, phase,sent\n0.5,offboard,1\n\n,stopping\n").unwrap();
        let (c_t, c_phase, c_sent) = (t.column("t").unwrap(), t.column("phase").unwrap(), t.column("sent").unwrap());
        let rows = t.rows();
        assert_eq!(rows.len(), 2, "the blank line is skipped");
        assert_eq!((rows[0].num(c_t), rows[0].text(c_phase), rows[0].flag(c_sent)), (0.5, "offboard", true));
        assert_eq!((rows[1].line, rows[1].text(c_phase), rows[1].flag(c_sent)), (4, "stopping", false));
        assert!(rows[1].num(c_t).is_nan(), "an empty cell reads as NaN");
        assert_eq!(t.column("tau").unwrap_err().to_string(), "flight.csv: no column `tau`");
        assert!(t.optional("tau").is_none());
        assert_eq!(CsvTable::parse(path, "").unwrap_err().to_string(), "flight.csv: empty (no header line)");
    }
}

//! One typed result table ([`MetricsTable`]) with three renderings: Markdown (what the commands
//! print), JSON and HTML (the reports). The reports build their tables from it instead of parsing
//! the printed Markdown.

use std::fmt::Write as _;

/// One cell of a [`MetricsTable`].
#[derive(Debug, Clone, PartialEq)]
pub enum Cell {
    /// Text (a method's name, a protocol).
    Text(String),
    /// A number shown with `decimals` decimals (JSON keeps it in full).
    Number {
        /// The value.
        value: f64,
        /// Decimals in Markdown and HTML.
        decimals: usize,
    },
    /// `mean ± std`, shown with `decimals` decimals.
    MeanStd {
        /// Mean.
        mean: f64,
        /// Standard deviation.
        std: f64,
        /// Decimals in Markdown and HTML.
        decimals: usize,
    },
    /// An integer count.
    Count(usize),
    /// No value (`-`).
    Missing,
}

impl Cell {
    /// A number with `decimals` decimals.
    pub fn num(value: f64, decimals: usize) -> Self {
        Self::Number { value, decimals }
    }

    /// A number with `decimals` decimals, or `-` when `None`.
    pub fn opt(value: Option<f64>, decimals: usize) -> Self {
        value.map_or(Self::Missing, |v| Self::num(v, decimals))
    }

    /// The cell as the Markdown and HTML tables show it.
    pub fn text(&self) -> String {
        match self {
            Cell::Text(s) => s.clone(),
            Cell::Number { value, decimals } => format!("{value:.decimals$}"),
            Cell::MeanStd {
                mean,
                std,
                decimals,
            } => format!("{mean:.decimals$} ± {std:.decimals$}"),
            Cell::Count(n) => n.to_string(),
            Cell::Missing => "-".into(),
        }
    }

    fn json(&self) -> serde_json::Value {
        let num =
            |v: f64| serde_json::Number::from_f64(v).map_or(serde_json::Value::Null, Into::into);
        match self {
            Cell::Text(s) => s.clone().into(),
            Cell::Number { value, .. } => num(*value),
            Cell::MeanStd { mean, std, .. } => {
                serde_json::json!({ "mean": num(*mean), "std": num(*std) })
            }
            Cell::Count(n) => (*n).into(),
            Cell::Missing => serde_json::Value::Null,
        }
    }

    fn is_numeric(&self) -> bool {
        !matches!(self, Cell::Text(_))
    }
}

/// A result table: a caption, named columns, rows of cells, and notes under it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MetricsTable {
    /// The line above the table (what was evaluated, how).
    pub caption: String,
    /// Column names.
    pub columns: Vec<String>,
    /// Rows, each with one cell per column.
    pub rows: Vec<Vec<Cell>>,
    /// Lines under the table.
    pub notes: Vec<String>,
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

impl MetricsTable {
    /// A table with `caption` and `columns`, no rows yet.
    pub fn new(caption: impl Into<String>, columns: &[&str]) -> Self {
        Self {
            caption: caption.into(),
            columns: columns.iter().map(|c| c.to_string()).collect(),
            rows: Vec::new(),
            notes: Vec::new(),
        }
    }

    /// Markdown: the caption, a blank line, the pipe table, then each note after a blank line.
    pub fn markdown(&self) -> String {
        let mut s = String::new();
        if !self.caption.is_empty() {
            let _ = write!(s, "{}\n\n", self.caption);
        }
        let _ = writeln!(s, "| {} |", self.columns.join(" | "));
        let _ = writeln!(s, "|{}", "---|".repeat(self.columns.len()));
        for row in &self.rows {
            let cells: Vec<String> = row.iter().map(Cell::text).collect();
            let _ = writeln!(s, "| {} |", cells.join(" | "));
        }
        for n in &self.notes {
            let _ = write!(s, "\n{n}\n");
        }
        s
    }

    /// JSON: `{"caption", "columns", "rows": [{column: value}], "notes"}`, numbers in full
    /// (non-finite ones and missing values as `null`, mean ± std as `{"mean", "std"}`).
    pub fn json(&self) -> serde_json::Value {
        let rows: Vec<serde_json::Value> = self
            .rows
            .iter()
            .map(|row| {
                let obj: serde_json::Map<String, serde_json::Value> = self
                    .columns
                    .iter()
                    .zip(row)
                    .map(|(c, v)| (c.clone(), v.json()))
                    .collect();
                obj.into()
            })
            .collect();
        serde_json::json!({
            "caption": self.caption,
            "columns": self.columns,
            "rows": rows,
            "notes": self.notes,
        })
    }

    /// HTML: a `<table>` with the caption and a header row, numbers right-aligned
    /// (`class="num"`), then each note as a paragraph; text is escaped.
    pub fn html(&self) -> String {
        let mut s = String::from("<table>\n");
        if !self.caption.is_empty() {
            let _ = writeln!(s, "<caption>{}</caption>", escape(&self.caption));
        }
        s.push_str("<thead><tr>");
        for c in &self.columns {
            let _ = write!(s, "<th>{}</th>", escape(c));
        }
        s.push_str("</tr></thead>\n<tbody>\n");
        for row in &self.rows {
            s.push_str("<tr>");
            for c in row {
                let class = if c.is_numeric() { " class=\"num\"" } else { "" };
                let _ = write!(s, "<td{class}>{}</td>", escape(&c.text()));
            }
            s.push_str("</tr>\n");
        }
        s.push_str("</tbody>\n</table>\n");
        for n in &self.notes {
            let _ = writeln!(s, "<p class=\"note\">{}</p>", escape(n));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> MetricsTable {
        let mut t = MetricsTable::new("KITTI <eigen>", &["Method", "Abs Rel", "ATE", "n"]);
        t.rows.push(vec![
            Cell::Text("a&b".into()),
            Cell::num(0.12345, 3),
            Cell::MeanStd {
                mean: 0.01,
                std: 0.002,
                decimals: 4,
            },
            Cell::Count(7),
        ]);
        t.rows.push(vec![
            Cell::Text("c".into()),
            Cell::opt(None, 3),
            Cell::Missing,
            Cell::num(f64::NAN, 1),
        ]);
        t.notes.push("ratio 1.0".into());
        t
    }

    #[test]
    fn markdown_json_and_html_hold_the_same_cells() {
        let t = table();
        assert_eq!(
            t.markdown(),
            "KITTI <eigen>\n\n| Method | Abs Rel | ATE | n |\n|---|---|---|---|\n\
             | a&b | 0.123 | 0.0100 ± 0.0020 | 7 |\n| c | - | - | NaN |\n\nratio 1.0\n"
        );
        let j = t.json();
        assert_eq!(j["rows"][0]["Abs Rel"], 0.12345);
        assert_eq!(j["rows"][0]["ATE"]["std"], 0.002);
        assert_eq!(j["rows"][0]["n"], 7);
        assert!(j["rows"][1]["Abs Rel"].is_null() && j["rows"][1]["n"].is_null());
        assert_eq!(j["columns"][3], "n");
        let h = t.html();
        assert!(h.contains("<caption>KITTI &lt;eigen&gt;</caption>"), "{h}");
        assert!(
            h.contains("<tr><td>a&amp;b</td><td class=\"num\">0.123</td>"),
            "{h}"
        );
        assert!(h.contains("<th>Abs Rel</th>") && h.contains("<p class=\"note\">ratio 1.0</p>"));
    }
}

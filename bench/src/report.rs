//! Output: aligned text tables for people, JSON Lines (one object per line) for machines.

use std::io::Write as _;

use sdm_service::engine::simd::{self, Level};
use serde::Serialize;

/// A text table with a header row; columns are right-aligned except the first.
#[derive(Debug, Clone, Default)]
pub struct Table {
    headers: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    /// A table with these column headers.
    pub fn new<S: Into<String>>(headers: impl IntoIterator<Item = S>) -> Self {
        Self {
            headers: headers.into_iter().map(Into::into).collect(),
            rows: Vec::new(),
        }
    }

    /// Appends a row (missing cells are left empty, extra cells are dropped).
    pub fn push<S: Into<String>>(&mut self, cells: impl IntoIterator<Item = S>) {
        let mut row: Vec<String> = cells.into_iter().map(Into::into).collect();
        row.resize(self.headers.len(), String::new());
        self.rows.push(row);
    }

    /// The table as text, one line per row, ending in a newline.
    pub fn render(&self) -> String {
        let mut widths: Vec<usize> = self.headers.iter().map(|h| h.chars().count()).collect();
        for row in &self.rows {
            for (w, c) in widths.iter_mut().zip(row) {
                *w = (*w).max(c.chars().count());
            }
        }
        let line = |cells: &[String]| {
            let mut s = String::new();
            for (i, (c, w)) in cells.iter().zip(&widths).enumerate() {
                if i > 0 {
                    s.push_str("  ");
                }
                let pad = w - c.chars().count();
                if i == 0 {
                    s.push_str(c);
                    s.push_str(&" ".repeat(pad));
                } else {
                    s.push_str(&" ".repeat(pad));
                    s.push_str(c);
                }
            }
            s.trim_end().to_owned()
        };
        let mut out = line(&self.headers);
        out.push('\n');
        for row in &self.rows {
            out.push_str(&line(row));
            out.push('\n');
        }
        out
    }
}

/// The CPU model (or "unknown") and the SIMD dispatch level in force, with the detected one.
pub fn machine() -> (String, Level, Level) {
    let cpu = simd::cpu_model().unwrap_or_else(|| "unknown".to_owned());
    (cpu, simd::level(), simd::detected())
}

/// The line above every table: which CPU and which dispatch level produced it.
pub fn machine_header() -> String {
    let (cpu, level, detected) = machine();
    format!("# cpu: {cpu}; simd: {level} (detected {detected})")
}

/// Prints each row as one JSON object on its own line (JSON Lines), with the keys
/// `cpu_model`, `simd_level` and `simd_detected` added to every object.
pub fn print_json_lines<T: Serialize>(rows: &[T]) -> anyhow::Result<()> {
    let (cpu, level, detected) = machine();
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    for row in rows {
        let mut value = serde_json::to_value(row)?;
        if let serde_json::Value::Object(map) = &mut value {
            map.insert("cpu_model".to_owned(), cpu.clone().into());
            map.insert("simd_level".to_owned(), level.as_str().into());
            map.insert("simd_detected".to_owned(), detected.as_str().into());
        }
        serde_json::to_writer(&mut out, &value)?;
        out.write_all(b"\n")?;
    }
    out.flush()?;
    Ok(())
}

/// A number of microseconds for a table: 3 significant figures, at most 3 decimals.
pub fn us(x: f64) -> String {
    if !x.is_finite() {
        return "-".to_owned();
    }
    let decimals = if x >= 100.0 {
        0
    } else if x >= 10.0 {
        1
    } else if x >= 1.0 {
        2
    } else {
        3
    };
    format!("{x:.decimals$}")
}

/// A rate or count with thousands separators (`12 345`).
pub fn count(x: f64) -> String {
    if !x.is_finite() {
        return "-".to_owned();
    }
    let n = x.round() as u64;
    let digits = n.to_string();
    let mut out = String::new();
    for (i, ch) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(' ');
        }
        out.push(ch);
    }
    out
}

/// Bytes in human units (B, KiB, MiB, GiB).
pub fn bytes(n: u64) -> String {
    const UNITS: [&str; 4] = ["B", "KiB", "MiB", "GiB"];
    let mut v = n as f64;
    let mut unit = 0;
    while v >= 1024.0 && unit + 1 < UNITS.len() {
        v /= 1024.0;
        unit += 1;
    }
    if unit == 0 {
        format!("{n} B")
    } else {
        format!("{v:.1} {}", UNITS[unit])
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

    use super::*;

    #[test]
    fn a_table_aligns_its_columns() {
        let mut t = Table::new(["mode", "p50"]);
        t.push(["arithmetic", "1.5"]);
        t.push(["binary", "12.25"]);
        let text = t.render();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "mode          p50");
        assert_eq!(lines[1], "arithmetic    1.5");
        assert_eq!(lines[2], "binary      12.25");
    }

    #[test]
    fn numbers_are_formatted_for_people() {
        assert_eq!(us(0.1234), "0.123");
        assert_eq!(us(12.34), "12.3");
        assert_eq!(us(1234.6), "1235");
        assert_eq!(count(1_234_567.0), "1 234 567");
        assert_eq!(count(999.0), "999");
        assert_eq!(bytes(512), "512 B");
        assert_eq!(bytes(3 * 1024 * 1024), "3.0 MiB");
    }
}

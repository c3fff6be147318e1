//! Plain-text spectrum tables: `q S S_err` or `q S S_err D D_err` per line,
//! separated by whitespace or by commas, `#` starting a comment, blank lines
//! ignored. Every defect is refused with `FILE:LINE: cause`.

use crate::error::{Error, Result};

/// One data row and the line it came from (1-based).
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    pub line: usize,
    pub q: f64,
    pub s: f64,
    pub s_err: f64,
    /// Total director spectrum and its error, in five-column tables.
    pub d: Option<(f64, f64)>,
}

const NAMES3: [&str; 3] = ["q", "S", "S_err"];
const NAMES5: [&str; 5] = ["q", "S", "S_err", "D", "D_err"];

/// A field as it appears in a message: quoted, escaped, and cut if long.
fn show(field: &str) -> String {
    let cut: String = field.chars().take(32).collect();
    if cut.len() < field.len() {
        format!("{:?}...", cut)
    } else {
        format!("{cut:?}")
    }
}

/// A number's field as it appears in a message: as written, cut if long.
fn shown_number(field: &str) -> String {
    let cut: String = field.chars().take(32).collect();
    if cut.len() < field.len() {
        format!("{cut}...")
    } else {
        cut
    }
}

/// The fields of one line's data part (comment removed, trimmed, not empty).
fn fields(data: &str) -> std::result::Result<Vec<&str>, String> {
    if data.contains(',') {
        let f: Vec<&str> = data.split(',').map(str::trim).collect();
        if let Some(i) = f.iter().position(|x| x.is_empty()) {
            return Err(format!(
                "empty field {} (two commas in a row, or a comma at the start or end)",
                i + 1
            ));
        }
        Ok(f)
    } else {
        Ok(data.split_whitespace().collect())
    }
}

/// Parse a table. `file` names it in messages.
pub fn parse(bytes: &[u8], file: &str) -> Result<Vec<Row>> {
    let err = |line: usize, msg: String| Error::input(format!("{file}:{line}: {msg}"));
    let mut rows: Vec<Row> = Vec::new();
    // Column count and the line that set it.
    let mut width: Option<(usize, usize)> = None;
    let mut lines: Vec<&[u8]> = bytes.split(|&b| b == b'\n').collect();
    // The empty piece after a final newline (or of an empty file) is not a line.
    if lines.last().is_some_and(|l| l.is_empty()) {
        lines.pop();
    }
    let n_lines = lines.len();
    for (i, raw) in lines.into_iter().enumerate() {
        let line = i + 1;
        let raw = raw.strip_suffix(b"\r").unwrap_or(raw);
        if raw.contains(&0) {
            return Err(err(
                line,
                "binary content (a NUL byte): not a text table, and the file does not start with the HDF5 signature".into(),
            ));
        }
        let text = std::str::from_utf8(raw).map_err(|_| {
            err(
                line,
                "not UTF-8 text: not a text table, and the file does not start with the HDF5 signature"
                    .into(),
            )
        })?;
        // A byte-order mark some editors write (scene files accept it too).
        let text = if line == 1 {
            text.strip_prefix('\u{feff}').unwrap_or(text)
        } else {
            text
        };
        let data = text.split('#').next().unwrap_or("").trim();
        if data.is_empty() {
            continue;
        }
        let f = fields(data).map_err(|m| err(line, m))?;
        let (w, first) = *width.get_or_insert((f.len(), line));
        if f.len() != w {
            let names = if w == 3 {
                NAMES3.join(" ")
            } else {
                NAMES5.join(" ")
            };
            return Err(err(
                line,
                format!(
                    "{} fields, expected {w} ({names}) as on line {first}",
                    f.len()
                ),
            ));
        }
        if w != 3 && w != 5 {
            return Err(err(
                line,
                format!(
                    "{w} fields; a table has 3 columns (q S S_err) or 5 (q S S_err D D_err){}",
                    if w < 3 {
                        ": is the error column missing?"
                    } else {
                        ""
                    }
                ),
            ));
        }
        let names: &[&str] = if w == 3 { &NAMES3 } else { &NAMES5 };
        let mut v = [0.0; 5];
        for (k, (x, name)) in f.iter().zip(names).enumerate() {
            let val: f64 = x.parse().map_err(|_| {
                err(
                    line,
                    format!(
                        "{name} = {} is not a number{}",
                        show(x),
                        if rows.is_empty() && width == Some((w, line)) {
                            " (a header line must start with #)"
                        } else {
                            ""
                        }
                    ),
                )
            })?;
            if !val.is_finite() {
                return Err(err(
                    line,
                    format!("{name} = {} is not finite", shown_number(x)),
                ));
            }
            let positive = match k {
                0 => "q must be > 0",
                1 | 3 => "a spectrum must be > 0",
                _ => "an error must be > 0",
            };
            if val <= 0.0 {
                return Err(err(
                    line,
                    format!("{name} = {}: {positive}", shown_number(x)),
                ));
            }
            v[k] = val;
        }
        rows.push(Row {
            line,
            q: v[0],
            s: v[1],
            s_err: v[2],
            d: (w == 5).then_some((v[3], v[4])),
        });
    }
    if rows.is_empty() {
        let why = if n_lines == 0 {
            "the file is empty".to_string()
        } else {
            format!("all {n_lines} lines are comments or blank")
        };
        return Err(err(n_lines.max(1), format!("no data rows: {why}")));
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(text: &str) -> String {
        parse(text.as_bytes(), "t.txt").unwrap_err().to_string()
    }

    #[test]
    fn reads_whitespace_commas_comments_crlf() {
        let r = parse(
            b"# header\n\n1 2 3\n 0.5,\t4 , 1e-1 # note\r\n2\t3\t4\n",
            "t.txt",
        )
        .unwrap();
        assert_eq!(r.len(), 3);
        assert_eq!((r[1].line, r[1].q, r[1].s, r[1].s_err), (4, 0.5, 4.0, 0.1));
        assert!(r.iter().all(|x| x.d.is_none()));
        let r = parse(b"1 2 3 4 5\n", "t.txt").unwrap();
        assert_eq!(r[0].d, Some((4.0, 5.0)));
    }

    #[test]
    fn refuses_defects_naming_the_line() {
        assert_eq!(msg("1 2 3\n1 x 3\n"), "t.txt:2: S = \"x\" is not a number");
        assert!(msg("q S err\n1 2 3\n").contains("t.txt:1: q = \"q\" is not a number (a header"));
        assert_eq!(
            msg("1 2 3\n1 -2 3\n"),
            "t.txt:2: S = -2: a spectrum must be > 0"
        );
        assert_eq!(msg("1 2 0\n"), "t.txt:1: S_err = 0: an error must be > 0");
        assert_eq!(msg("0 2 1\n"), "t.txt:1: q = 0: q must be > 0");
        assert_eq!(msg("1 nan 1\n"), "t.txt:1: S = nan is not finite");
        assert_eq!(
            msg("1 2 3\n1 2\n"),
            "t.txt:2: 2 fields, expected 3 (q S S_err) as on line 1"
        );
        assert!(msg("1 2\n").starts_with("t.txt:1: 2 fields; a table has 3 columns"));
        assert_eq!(msg(""), "t.txt:1: no data rows: the file is empty");
        assert_eq!(
            msg("# a\n\n# b\n"),
            "t.txt:3: no data rows: all 3 lines are comments or blank"
        );
        assert!(msg("1,,2\n").starts_with("t.txt:1: empty field 2"));
        assert!(msg("1 2 3\n\u{0}\n").starts_with("t.txt:2: binary content"));
        // A long number is cut in the message, not echoed whole.
        let long = format!("1 {}9 1\n", "9".repeat(400));
        assert_eq!(
            msg(&long),
            format!("t.txt:1: S = {}... is not finite", "9".repeat(32))
        );
    }

    #[test]
    fn a_byte_order_mark_is_skipped() {
        let r = parse("\u{feff}0.1 2 3\n".as_bytes(), "t.txt").unwrap();
        assert_eq!((r[0].q, r[0].s), (0.1, 2.0));
    }
}

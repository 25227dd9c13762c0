//! Labels CSV files shared by `train` and `eval`: a header, a `file` column (a file
//! name, or a path relative to the CSV), a label column and, for leave-one-group-out,
//! a group column. Extra columns are ignored.

use anyhow::{bail, Context};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// A clip's label and, when a group column was asked for, its group.
pub type Entry = (String, Option<String>);

/// The rows of a labels CSV, matched to clip paths.
pub struct Labels {
    csv: PathBuf,
    by_path: HashMap<PathBuf, Entry>,
    /// `None` marks a bare name listed with two different entries: ambiguous.
    by_name: HashMap<String, Option<Entry>>,
    /// Rows naming a file that is not there relative to the CSV: their line and `file`.
    absent: Vec<(usize, String)>,
}

impl Labels {
    /// Reads `csv_path`; `label_column` (and `group_column`, if given) must exist.
    pub fn read(
        csv_path: &Path,
        label_column: &str,
        group_column: Option<&str>,
    ) -> anyhow::Result<Labels> {
        let mut rdr = csv::Reader::from_path(csv_path)
            .with_context(|| format!("{}: cannot open the labels CSV", csv_path.display()))?;
        let headers = rdr
            .headers()
            .with_context(|| format!("{}: cannot read the header", csv_path.display()))?
            .clone();
        let cols = || headers.iter().collect::<Vec<_>>().join(", ");
        let find = |name: &str, what: &str| {
            headers
                .iter()
                .position(|h| h.trim() == name)
                .with_context(|| {
                    format!(
                        "{}: no `{name}` column{what} (columns: {})",
                        csv_path.display(),
                        cols()
                    )
                })
        };
        let fcol = find("file", "")?;
        let lcol = find(label_column, " for --label-column")?;
        let gcol = group_column
            .map(|g| find(g, " for --hold-out-column"))
            .transpose()?;
        let dir = csv_path.parent().unwrap_or(Path::new("."));
        let mut by_path = HashMap::new();
        let mut by_name: HashMap<String, Option<Entry>> = HashMap::new();
        let mut absent = Vec::new();
        for (k, rec) in rdr.records().enumerate() {
            let line = k + 2;
            let rec = rec.with_context(|| format!("{}: line {line}", csv_path.display()))?;
            let field = |c: usize, name: &str| -> anyhow::Result<String> {
                let v = rec.get(c).unwrap_or("").trim();
                if v.is_empty() {
                    bail!("{}: line {line}: empty `{name}` field", csv_path.display());
                }
                Ok(v.to_string())
            };
            let file = field(fcol, "file")?;
            let entry: Entry = (
                field(lcol, label_column)?,
                match (gcol, group_column) {
                    (Some(c), Some(g)) => Some(field(c, g)?),
                    _ => None,
                },
            );
            match dir.join(&file).canonicalize() {
                Ok(c) => {
                    by_path.insert(c, entry.clone());
                }
                Err(_) => absent.push((line, file.clone())),
            }
            if !file.contains(['/', '\\']) {
                // The same bare name with two entries is ambiguous: remember that.
                let e = by_name
                    .entry(file.clone())
                    .or_insert_with(|| Some(entry.clone()));
                if e.as_ref() != Some(&entry) {
                    *e = None;
                }
            }
        }
        Ok(Labels {
            csv: csv_path.to_owned(),
            by_path,
            by_name,
            absent,
        })
    }

    /// Refuses a row naming a file that does not exist: not relative to the CSV and, for a
    /// bare name, not the name of any of `files` (the clips found). A typo in the CSV would
    /// otherwise drop the row without a word, while an unlisted file is an error.
    pub fn check_rows(&self, files: &[PathBuf]) -> anyhow::Result<()> {
        let bad: Vec<&(usize, String)> = self
            .absent
            .iter()
            .filter(|(_, f)| {
                f.contains(['/', '\\'])
                    || !files
                        .iter()
                        .any(|p| p.file_name().is_some_and(|n| n == f.as_str()))
            })
            .collect();
        let Some((line, file)) = bad.first() else {
            return Ok(());
        };
        bail!(
            "{}: line {line}: `{file}` does not exist (relative to the CSV, or among the clips \
             given){}; fix the row or remove it",
            self.csv.display(),
            match bad.len() - 1 {
                0 => String::new(),
                1 => " (and 1 more row names no file)".into(),
                n => format!(" (and {n} more rows name no file)"),
            }
        )
    }

    /// The entry of `file`: by its path first, then by its bare name.
    pub fn get(&self, file: &Path) -> anyhow::Result<Entry> {
        if let Some(e) = file.canonicalize().ok().and_then(|c| self.by_path.get(&c)) {
            return Ok(e.clone());
        }
        let name = file
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        match self.by_name.get(&name) {
            Some(Some(e)) => Ok(e.clone()),
            Some(None) => bail!(
                "{}: `{name}` has several labels in {}; give its path relative to the CSV",
                file.display(),
                self.csv.display()
            ),
            None => bail!(
                "{}: not listed in {} (add a row, or leave the file out)",
                file.display(),
                self.csv.display()
            ),
        }
    }
}

/// The column names of a labels CSV's header.
pub fn columns(csv_path: &Path) -> anyhow::Result<Vec<String>> {
    let mut rdr = csv::Reader::from_path(csv_path)
        .with_context(|| format!("{}: cannot open the labels CSV", csv_path.display()))?;
    Ok(rdr
        .headers()
        .with_context(|| format!("{}: cannot read the header", csv_path.display()))?
        .iter()
        .map(str::to_string)
        .collect())
}

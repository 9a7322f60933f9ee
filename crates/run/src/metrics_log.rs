//! `metrics.csv`: one row per validation, appended with flush + fsync, so a killed run loses at
//! most the row being written; on resume the file is cut back to the checkpoint's row count.
//! `train.jsonl` ([`IterationLog`]): one JSON line per training iteration and per validation,
//! cut back on resume to the checkpoint's iteration.

use crate::error::{Result, RunError};
use ksgn_plumbing::IoError;
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// The columns before the validation metrics.
pub const LEADING_COLUMNS: [&str; 5] = ["iteration", "epoch", "train_loss", "train_loss_obj", "train_loss_pred"];
/// The last column.
pub const WALL_COLUMN: &str = "wall_s";

/// One row of `metrics.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct MetricsRow {
    /// Iterations completed when the row was written.
    pub iteration: u64,
    /// Fractional epoch (iterations / training scans).
    pub epoch: f64,
    /// Training losses averaged over the iterations since the previous row: total, object, predicate.
    pub train_loss: [f64; 3],
    /// Validation metrics, name and value, in a fixed order.
    pub metrics: Vec<(String, f64)>,
    /// Training wall time so far, in seconds (summed across resumes).
    pub wall_s: f64,
}

pub struct MetricsLog {
    path: PathBuf,
    file: File,
    rows: u64,
    header: Option<Vec<String>>,
}

impl MetricsLog {
    /// Opens (creating if needed) the log and keeps its first `keep_rows` data rows, dropping any
    /// rows written after the checkpoint being resumed.
    pub fn open(path: &Path, keep_rows: u64) -> Result<MetricsLog> {
        let io = IoError::at(path);
        let mut header = None;
        let mut keep_bytes = 0u64;
        let mut rows = 0u64;
        if path.exists() {
            let mut reader = BufReader::new(File::open(path).map_err(io)?);
            let mut line = String::new();
            let mut offset = 0u64;
            let mut line_no = 0usize;
            loop {
                line.clear();
                let n = reader.read_line(&mut line).map_err(io)?;
                if n == 0 || !line.ends_with('\n') {
                    break; // EOF, or a torn last line from a kill
                }
                line_no += 1;
                if line_no == 1 {
                    header = Some(line.trim_end().split(',').map(str::to_string).collect::<Vec<_>>());
                } else if rows < keep_rows {
                    rows += 1;
                } else {
                    break;
                }
                offset += n as u64;
                keep_bytes = offset;
            }
            if rows < keep_rows {
                return Err(RunError::Format {
                    path: path.into(),
                    msg: format!("has {rows} complete rows but the checkpoint recorded {keep_rows}"),
                });
            }
        }
        let mut file = OpenOptions::new().create(true).read(true).write(true).truncate(false).open(path).map_err(io)?;
        file.set_len(keep_bytes).map_err(io)?;
        file.seek(SeekFrom::End(0)).map_err(io)?;
        if keep_bytes == 0 {
            header = None;
        }
        Ok(MetricsLog { path: path.into(), file, rows, header })
    }

    /// Number of data rows in the file.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Appends a row (writing the header first if the file is empty) and syncs it to disk.
    pub fn append(&mut self, row: &MetricsRow) -> Result<()> {
        let columns: Vec<String> = LEADING_COLUMNS
            .iter()
            .map(|s| s.to_string())
            .chain(row.metrics.iter().map(|(k, _)| k.clone()))
            .chain(std::iter::once(WALL_COLUMN.to_string()))
            .collect();
        let mut out = String::new();
        match &self.header {
            None => {
                out.push_str(&columns.join(","));
                out.push('\n');
                self.header = Some(columns);
            }
            Some(h) if *h != columns => {
                return Err(RunError::Format {
                    path: self.path.clone(),
                    msg: format!("row columns {columns:?} differ from the header {h:?}"),
                })
            }
            Some(_) => {}
        }
        let mut fields = vec![row.iteration.to_string(), format!("{:.4}", row.epoch)];
        fields.extend(row.train_loss.iter().map(|x| format!("{x:.6}")));
        fields.extend(row.metrics.iter().map(|(_, x)| format!("{x:.6}")));
        fields.push(format!("{:.2}", row.wall_s));
        out.push_str(&fields.join(","));
        out.push('\n');
        let io = IoError::at(&self.path);
        self.file.write_all(out.as_bytes()).map_err(io)?;
        self.file.flush().map_err(io)?;
        self.file.sync_data().map_err(io)?;
        self.rows += 1;
        Ok(())
    }
}

/// The per-iteration log beside `metrics.csv`.
pub const ITERATION_LOG: &str = "train.jsonl";

/// `train.jsonl`: `{"iteration":N,"loss":..,"loss_obj":..,"loss_pred":..,"wall_s":..}` after
/// every iteration that trained a scene, `{"iteration":N,"validation":{..},"wall_s":..}` after
/// every validation. Lines are buffered and reach the disk at [`IterationLog::sync`] (each
/// checkpoint), so a resumed run rewrites exactly the lines after its checkpoint.
pub struct IterationLog {
    path: PathBuf,
    file: std::io::BufWriter<File>,
}

impl IterationLog {
    /// Opens (creating if needed) the log, keeping the lines of iterations up to `keep_through`
    /// (the resumed checkpoint's iteration) and dropping later ones and a torn last line.
    pub fn open(path: &Path, keep_through: u64) -> Result<IterationLog> {
        let io = IoError::at(path);
        let mut keep_bytes = 0u64;
        if path.exists() {
            let mut reader = BufReader::new(File::open(path).map_err(io)?);
            let mut line = String::new();
            let mut line_no = 0usize;
            loop {
                line.clear();
                let n = reader.read_line(&mut line).map_err(io)?;
                if n == 0 || !line.ends_with('\n') {
                    break;
                }
                line_no += 1;
                let iteration = serde_json::from_str::<serde_json::Value>(&line)
                    .ok()
                    .and_then(|v| v.get("iteration").and_then(|i| i.as_u64()))
                    .ok_or_else(|| RunError::Format {
                        path: path.into(),
                        msg: format!("line {line_no}: not a JSON object with an \"iteration\" count"),
                    })?;
                if iteration > keep_through {
                    break;
                }
                keep_bytes += n as u64;
            }
        }
        let mut file = OpenOptions::new().create(true).read(true).write(true).truncate(false).open(path).map_err(io)?;
        file.set_len(keep_bytes).map_err(io)?;
        file.seek(SeekFrom::End(0)).map_err(io)?;
        Ok(IterationLog { path: path.into(), file: std::io::BufWriter::new(file) })
    }

    fn line(&mut self, value: serde_json::Value) -> Result<()> {
        let mut text = value.to_string();
        text.push('\n');
        self.file.write_all(text.as_bytes()).map_err(IoError::at(&self.path))?;
        Ok(())
    }

    /// The losses of one iteration (total, object, predicate).
    pub fn iteration(&mut self, iteration: u64, loss: [f64; 3], wall_s: f64) -> Result<()> {
        self.line(serde_json::json!({
            "iteration": iteration, "loss": loss[0], "loss_obj": loss[1], "loss_pred": loss[2], "wall_s": wall_s,
        }))
    }

    /// The validation metrics after `iteration`.
    pub fn validation(&mut self, iteration: u64, metrics: &[(String, f64)], wall_s: f64) -> Result<()> {
        let metrics: serde_json::Map<String, serde_json::Value> =
            metrics.iter().map(|(k, v)| (k.clone(), serde_json::json!(v))).collect();
        self.line(serde_json::json!({ "iteration": iteration, "validation": metrics, "wall_s": wall_s }))
    }

    /// Writes the buffered lines through to the disk (before a checkpoint names the iteration).
    pub fn sync(&mut self) -> Result<()> {
        let io = IoError::at(&self.path);
        self.file.flush().map_err(io)?;
        self.file.get_ref().sync_data().map_err(io)?;
        Ok(())
    }
}

/// Reads `metrics.csv` back: the header and every data row as numbers.
pub fn read_metrics_csv(path: &Path) -> Result<(Vec<String>, Vec<Vec<f64>>)> {
    let text = ksgn_plumbing::read_to_string(path)?;
    let mut lines = text.lines();
    let header: Vec<String> = match lines.next() {
        Some(h) => h.split(',').map(str::to_string).collect(),
        None => return Ok((Vec::new(), Vec::new())),
    };
    let mut rows = Vec::new();
    for (i, line) in lines.enumerate() {
        let row = line
            .split(',')
            .map(|f| f.parse::<f64>())
            .collect::<std::result::Result<Vec<_>, _>>()
            .map_err(|e| RunError::Format { path: path.into(), msg: format!("line {}: {e}", i + 2) })?;
        if row.len() != header.len() {
            return Err(RunError::Format {
                path: path.into(),
                msg: format!("line {}: {} fields, header has {}", i + 2, row.len(), header.len()),
            });
        }
        rows.push(row);
    }
    Ok((header, rows))
}

/// The training loss of every iteration in a `train.jsonl` (`(iteration, loss)` in file
/// order; validation lines skipped). A torn last line (a killed run) is ignored.
pub fn read_iteration_losses(path: &Path) -> Result<Vec<(u64, f64)>> {
    let text = ksgn_plumbing::read_to_string(path)?;
    let complete = if text.ends_with('\n') { text.as_str() } else { text.rsplit_once('\n').map_or("", |(a, _)| a) };
    let mut out = Vec::new();
    for (i, line) in complete.lines().enumerate() {
        let bad = |msg: &str| RunError::Format { path: path.into(), msg: format!("line {}: {msg}", i + 1) };
        let v: serde_json::Value = serde_json::from_str(line).map_err(|e| bad(&e.to_string()))?;
        let iteration = v.get("iteration").and_then(|x| x.as_u64()).ok_or_else(|| bad("no \"iteration\" count"))?;
        if let Some(loss) = v.get("loss") {
            // serde_json writes a NaN loss as null.
            out.push((iteration, loss.as_f64().unwrap_or(f64::NAN)));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iteration_losses_skip_validations_and_a_torn_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(ITERATION_LOG);
        let mut log = IterationLog::open(&path, 0).unwrap();
        log.iteration(1, [2.0, 1.0, 1.0], 0.1).unwrap();
        log.validation(1, &[("re".into(), 0.5)], 0.2).unwrap();
        log.iteration(2, [f64::NAN, 1.0, 1.0], 0.3).unwrap();
        log.sync().unwrap();
        let mut text = std::fs::read_to_string(&path).unwrap();
        text.push_str("{\"iteration\":3,\"lo");
        std::fs::write(&path, &text).unwrap();
        let losses = read_iteration_losses(&path).unwrap();
        assert_eq!(losses.len(), 2);
        assert_eq!(losses[0], (1, 2.0));
        assert!(losses[1].0 == 2 && losses[1].1.is_nan());
        std::fs::write(&path, "{\"loss\":1.0}\n").unwrap();
        let e = read_iteration_losses(&path).unwrap_err().to_string();
        assert!(e.contains("line 1") && e.contains("iteration"), "{e}");
    }

    fn row(it: u64) -> MetricsRow {
        MetricsRow {
            iteration: it,
            epoch: it as f64 / 4.0,
            train_loss: [1.0, 0.5, 0.25],
            metrics: vec![("re".into(), 0.1 * it as f64), ("obj_at_1".into(), 0.5)],
            wall_s: 1.0,
        }
    }

    #[test]
    fn rows_are_kept_truncated_and_appended() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("metrics.csv");
        let mut log = MetricsLog::open(&p, 0).unwrap();
        for it in 1..=3 {
            log.append(&row(it)).unwrap();
        }
        drop(log);
        // a torn line from a kill mid-write
        std::fs::OpenOptions::new().append(true).open(&p).unwrap().write_all(b"4,1.0,0.3").unwrap();
        let mut log = MetricsLog::open(&p, 2).unwrap();
        assert_eq!(log.rows(), 2);
        log.append(&row(5)).unwrap();
        let (h, rows) = read_metrics_csv(&p).unwrap();
        assert_eq!(
            h,
            ["iteration", "epoch", "train_loss", "train_loss_obj", "train_loss_pred", "re", "obj_at_1", "wall_s"]
        );
        assert_eq!(rows.iter().map(|r| r[0] as u64).collect::<Vec<_>>(), [1, 2, 5]);
        assert!(MetricsLog::open(&p, 4).is_err(), "more rows claimed than present");
        let mut bad = row(6);
        bad.metrics.pop();
        let mut log = MetricsLog::open(&p, 3).unwrap();
        assert!(log.append(&bad).is_err(), "column mismatch is rejected");
    }
}

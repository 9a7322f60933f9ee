//! Convergence plots (validation RE and training loss against the iteration, per row the mean
//! over its seeds with a min–max band): the study's `plots/` and `ksgn plot` of any runs, drawn
//! by one function ([`write_convergence_plots`]) with the study's titles and file names.

use crate::table::{labelled_runs, row_rank};
use crate::{validation_curve, Result};
use ksgn_eval::CurvePoint;
use ksgn_run::metrics_log::{read_iteration_losses, ITERATION_LOG};
use ksgn_vocab::Setting;
use std::path::{Path, PathBuf};

/// Where a row's training-loss curve comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LossCurve {
    /// `metrics.csv`'s `train_loss`: the mean since the previous validation, one point per
    /// validation (the study's plots: every run has it).
    Validations,
    /// `train.jsonl`'s loss of every iteration, averaged in [`LOSS_BINS`] bins, when every seed
    /// of the row has the file; otherwise as `Validations`.
    Smoothed,
}

/// Points of a smoothed training-loss curve.
pub const LOSS_BINS: u64 = 100;

/// One row of a plot: its label and the run directories of its seeds.
pub type PlotRow = (String, Vec<PathBuf>);

/// Draws `<dir>/<setting>-val-re.{png,svg}` and `<dir>/<setting>-train-loss.{png,svg}` of
/// `rows`; returns the files written.
pub fn write_convergence_plots(
    dir: &Path,
    setting: Setting,
    rows: &[PlotRow],
    loss: LossCurve,
) -> Result<Vec<PathBuf>> {
    let mut re_curves: Vec<(String, Vec<CurvePoint>)> = Vec::new();
    let mut loss_curves: Vec<(String, Vec<CurvePoint>)> = Vec::new();
    let mut smoothed_bin = None;
    for (label, dirs) in rows {
        let band = |column: &str| -> Result<Vec<CurvePoint>> {
            let curves = dirs.iter().map(|d| validation_curve(d, column)).collect::<Result<Vec<_>>>()?;
            Ok(ksgn_eval::seed_band(&curves))
        };
        let seeds = dirs.len();
        let name = if seeds > 1 { format!("{label} ({seeds} seeds)") } else { label.to_string() };
        // Percent, as in the tables (metrics.csv keeps fractions).
        let percent = |c: Vec<CurvePoint>| c.into_iter().map(|p| p.scaled(100.0)).collect::<Vec<_>>();
        re_curves.push((name.clone(), percent(band("re")?)));
        let smoothed = match loss {
            LossCurve::Smoothed => smoothed_losses(dirs)?,
            LossCurve::Validations => None,
        };
        match smoothed {
            Some((bin, curve)) => {
                smoothed_bin = Some(bin);
                loss_curves.push((name, curve));
            }
            None => loss_curves.push((name, band("train_loss")?)),
        }
    }
    let s = setting.name();
    let files = |stem: &str| (dir.join(format!("{s}-{stem}.png")), dir.join(format!("{s}-{stem}.svg")));
    let (re_png, re_svg) = files("val-re");
    ksgn_eval::convergence_plot(
        &re_curves,
        &format!("Validation RE, {s} (mean over seeds, band: min–max)"),
        "RE (%)",
        &re_png,
        &re_svg,
    )?;
    let (loss_png, loss_svg) = files("train-loss");
    let title = match smoothed_bin {
        Some(bin) => format!("Training loss, {s} ({bin}-iteration means, mean over seeds, band: min–max)"),
        None => format!("Training loss, {s} (mean over seeds, band: min–max)"),
    };
    ksgn_eval::convergence_plot(&loss_curves, &title, "loss", &loss_png, &loss_svg)?;
    Ok(vec![re_png, re_svg, loss_png, loss_svg])
}

/// The row's training loss from every seed's `train.jsonl`, averaged over bins of equal width
/// (the longest run's iterations / [`LOSS_BINS`]; each point at its bin's last iteration), then
/// over seeds; `None` when a seed has no `train.jsonl`.
fn smoothed_losses(dirs: &[PathBuf]) -> Result<Option<(u64, Vec<CurvePoint>)>> {
    let mut per_seed = Vec::new();
    for d in dirs {
        let path = d.join(ITERATION_LOG);
        if !path.is_file() {
            return Ok(None);
        }
        per_seed.push(read_iteration_losses(&path)?);
    }
    let last = per_seed.iter().flat_map(|l| l.iter().map(|x| x.0)).max().unwrap_or(0);
    if last == 0 {
        return Ok(None);
    }
    let bin = last.div_ceil(LOSS_BINS).max(1);
    let curves: Vec<Vec<CurvePoint>> = per_seed.iter().map(|losses| binned(losses, bin)).collect();
    Ok(Some((bin, ksgn_eval::seed_band(&curves))))
}

/// Means of the finite losses in `((k−1)·bin, k·bin]`, at `k·bin`.
fn binned(losses: &[(u64, f64)], bin: u64) -> Vec<CurvePoint> {
    let mut sums: std::collections::BTreeMap<u64, (f64, usize)> = std::collections::BTreeMap::new();
    for &(it, loss) in losses.iter().filter(|(it, l)| *it > 0 && l.is_finite()) {
        let e = sums.entry(it.div_ceil(bin) * bin).or_default();
        e.0 += loss;
        e.1 += 1;
    }
    sums.into_iter().map(|(it, (sum, n))| CurvePoint::new(it, sum / n as f64)).collect()
}

/// `ksgn plot`: the convergence plots of the runs under `dirs` (found and grouped into rows as
/// `ksgn table` groups them), one pair per setting, into `out`; returns the files written and
/// which run went into which row.
pub fn plots_from_runs(dirs: &[PathBuf], out: &Path) -> Result<(Vec<PathBuf>, Vec<(PathBuf, String, Setting, u64)>)> {
    let mut runs = labelled_runs(dirs)?;
    runs.sort_by(|a, b| {
        (row_rank(&a.label), &a.label, a.config.setting.name(), a.config.seed).cmp(&(
            row_rank(&b.label),
            &b.label,
            b.config.setting.name(),
            b.config.seed,
        ))
    });
    ksgn_plumbing::create_dir_all(out)?;
    let mut settings: Vec<Setting> = runs.iter().map(|r| r.config.setting).collect();
    settings.sort_by_key(|s| s.name());
    settings.dedup();
    let mut written = Vec::new();
    for setting in settings {
        let mut rows: Vec<PlotRow> = Vec::new();
        for r in runs.iter().filter(|r| r.config.setting == setting) {
            match rows.iter_mut().find(|(label, _)| *label == r.label) {
                Some((_, dirs)) => dirs.push(r.dir.clone()),
                None => rows.push((r.label.clone(), vec![r.dir.clone()])),
            }
        }
        written.extend(write_convergence_plots(out, setting, &rows, LossCurve::Smoothed)?);
    }
    let listed = runs.into_iter().map(|r| (r.dir, r.label, r.config.setting, r.config.seed)).collect();
    Ok((written, listed))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn binned_losses_are_bin_means_at_bin_ends() {
        let losses = [(1, 4.0), (2, 2.0), (3, f64::NAN), (4, 1.0), (5, 3.0)];
        let c = binned(&losses, 2);
        let pts: Vec<(u64, f64)> = c.iter().map(|p| (p.iteration, p.value)).collect();
        assert_eq!(pts, [(2, 3.0), (4, 1.0), (6, 3.0)]);
    }
}

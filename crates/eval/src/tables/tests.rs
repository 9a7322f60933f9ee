//! Renderers on fixed metrics against golden files in `tests/golden/`.
//! `UPDATE_GOLDEN=1 cargo test -p ksgn-eval` rewrites them (review the diff before committing).

use super::*;
use crate::{evaluate, EvalConfig};
use std::path::PathBuf;

fn metrics(setting: Setting, re: f64, re_single: f64, obj1: f64, obj5: f64) -> Metrics {
    // An evaluation of no scenes has every metric undefined; fill in the four of Table II.
    let mut m = evaluate(&[], setting.labels(), &EvalConfig::default()).unwrap();
    m.re = re;
    m.re_single = re_single;
    m.obj_at_1 = obj1;
    m.obj_at_5 = obj5;
    m
}

fn run(model: &str, setting: Setting, seed: u64, v: [f64; 4]) -> RunResult {
    RunResult { model: model.into(), setting, seed, metrics: metrics(setting, v[0], v[1], v[2], v[3]) }
}

fn fixture() -> Vec<RunResult> {
    use Setting::*;
    vec![
        run("SGPN", O160R26, 1, [0.10, 0.30, 0.40, 0.70]),
        run("SGPN", O160R26, 2, [0.20, 0.40, 0.50, 0.80]),
        run("SGFN", O160R26, 1, [0.30, 0.40, 0.45, 0.75]),
        run("SGFN", O27R7, 1, [0.50, 0.60, 0.70, 0.90]),
        run("KSGN (internal KG)", O27R7, 1, [0.55, 0.65, 0.70, 0.95]),
        run("KSGN (external KG)", O160R26, 1, [0.35, f64::NAN, 0.50, 0.80]),
        run("KSGN (external KG)", O27R7, 1, [0.60, 0.62, 0.68, 0.92]),
        run("KSGN (external KG)", O27R7, 2, [0.62, 0.64, 0.70, 0.94]),
    ]
}

/// A reference list with one filled row, to exercise number rendering (test data, not the paper).
fn fixture_reference() -> Vec<ReferenceRow> {
    let mut rows = paper_reference_rows();
    rows.push(ReferenceRow {
        model: "Fixture & model_1".into(),
        setting: Setting::O27R7,
        re: Some(12.5),
        re_single: Some(25.0),
        obj1: None,
        obj5: Some(99.999),
    });
    rows
}

fn golden(name: &str, got: &str) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden").join(name);
    if std::env::var_os("UPDATE_GOLDEN").is_some() {
        std::fs::write(&path, got).unwrap();
        return;
    }
    let want = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(got, want, "{} differs (UPDATE_GOLDEN=1 rewrites it)", path.display());
}

const NOTE: &str = "Synthetic scans, quick preset: not comparable with the paper.\nSecond line.";

#[test]
fn table2_markdown_golden() {
    golden("table2.md", &table2_markdown(&fixture(), &fixture_reference(), NOTE));
}

#[test]
fn table2_latex_golden() {
    golden("table2.tex", &table2_latex(&fixture(), &fixture_reference(), NOTE));
}

#[test]
fn table2_csv_golden() {
    golden("table2.csv", &table2_csv(&fixture(), &fixture_reference()));
}

#[test]
fn ablation_markdown_golden() {
    use Setting::*;
    let results = vec![
        run("KSGN (KG none)", O27R7, 1, [0.40, 0.50, 0.60, 0.80]),
        run("KSGN (KG stats)", O27R7, 1, [0.45, 0.50, 0.61, 0.81]),
        run("KSGN (external, no VG)", O27R7, 1, [0.45, 0.52, 0.59, 0.82]),
        run("KSGN (T=1)", O27R7, 1, [0.30, 0.40, 0.55, 0.78]),
    ];
    golden("ablation.md", &ablation_markdown(&results));
}

#[test]
fn mean_std_and_bold_follow_the_definitions() {
    let md = table2_markdown(&fixture(), &[], "");
    // SGPN O160R26 RE: 10 and 20 → mean 15, sample std √50 = 7.07.
    assert!(md.contains("| SGPN | 2 | 15.00 ± 7.07 |"), "{md}");
    // Best O160R26 RE among ours is KSGN (external KG) at 35.00, O27R7 RE_single 65.00 (internal).
    assert!(md.contains("**35.00**") && md.contains("**65.00**"), "{md}");
    // Seeds differ per setting for the external-KG model: 1 and 2.
    assert!(md.contains("| KSGN (external KG) | 1/2 |"), "{md}");
    // Undefined (NaN) and not-run cells print as –; no reference rows → no n/a footnote.
    assert!(md.contains(" – "));
    assert!(!md.contains("n/a") && !md.contains("*Paper:*"));
    // Equal printed maxima are all bold.
    let tie =
        vec![run("A", Setting::O27R7, 1, [0.5, 0.5, 0.5, 0.5]), run("B", Setting::O27R7, 1, [0.5, 0.4, 0.5, 0.5])];
    let md = table2_markdown(&tie, &[], "");
    assert_eq!(md.matches("**50.00**").count(), 7, "{md}");
}

/// The reference rows are the paper's Table II (data/paper_table2.csv), in percent.
#[test]
fn paper_rows_are_table_ii_and_marked() {
    let rows = paper_reference_rows();
    assert_eq!(rows.len(), 8);
    assert!(rows.iter().all(|r| [r.re, r.re_single, r.obj1, r.obj5].iter().all(|v| v.is_some())));
    let get = |model: &str, setting| rows.iter().find(|r| r.model == model && r.setting == setting).unwrap();
    let ext = get("KSGN (external KG)", Setting::O160R26);
    assert!((ext.re.unwrap() - 13.0).abs() < 1e-9 && (ext.obj5.unwrap() - 74.2).abs() < 1e-9);
    let sgpn = get("SGPN", Setting::O27R7);
    assert!((sgpn.re_single.unwrap() - 38.5).abs() < 1e-9 && (sgpn.obj1.unwrap() - 42.0).abs() < 1e-9);
    assert!((get("KSGN (internal KG)", Setting::O27R7).obj1.unwrap() - 64.4).abs() < 1e-9);
    let md = table2_markdown(&fixture(), &rows, "");
    assert_eq!(md.matches("| *Paper:* ").count(), 4);
    assert!(
        md.contains("| *Paper:* SGFN | – | 11.30 | 16.90 | 50.40 | 75.40 | 41.70 | 41.70 | 62.40 | 92.30 |"),
        "{md}"
    );
    assert!(!md.contains("n/a"), "{md}");
}

#[test]
fn malformed_paper_tables_are_errors() {
    let ok = "# c\nmodel,o27r7_re\nsgpn,0.5\n";
    assert_eq!(parse_paper_table2(ok).unwrap()[0].re, Some(50.0));
    for (text, want) in [
        ("model,o27r7_recall\nsgpn,0.5\n", "unknown column"),
        ("model,o27r7_re\nsgxn,0.5\n", "unknown model key"),
        ("model,o27r7_re\nsgpn,half\n", "not a number"),
        ("name,o27r7_re\nsgpn,0.5\n", "first column"),
    ] {
        let e = parse_paper_table2(text).unwrap_err().to_string();
        assert!(e.contains(want) && e.contains("line"), "{want}: {e}");
    }
}

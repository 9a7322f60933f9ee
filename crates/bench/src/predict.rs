//! Inference benchmarks of `ksgn-predict`: latency per scene against the number of objects (and
//! the candidate edges that result), p50 / p99, 1 and 2 libtorch threads, for SGPN, SGFN and
//! KSGN; KSGN's one-shot latency on a 30-object scan; the online frame rate on a synthetic camera
//! sweep (with part and encoding reuse, against part reuse only and against recomputing every
//! frame from scratch) and its per-frame split; a PNG plot of latency against scene size.
//!
//! Models are **randomly initialised** (latency does not depend on the weights) with the
//! `quick` and `reference` layer sizes of `ksgn_model::ModelConfig`; KSGN uses the external-KG
//! path with a random knowledge graph of the real shapes ([`crate::model::random_kg`]).
//! Scenes are synthetic rooms from `ksgn_synth` (setting O160R26).

use anyhow::Context;
use ksgn_model::{build_model, ModelConfig, ModelKind, SceneGraphModel};
use ksgn_plumbing::machine;
use ksgn_pointcloud::config::PrepConfig;
use ksgn_pointcloud::prep::{GroundTruth, PreparedScan, SampleBuilder};
use ksgn_pointcloud::PointCloud;
use ksgn_predict::infer::{predict_prepared, PredictConfig};
use ksgn_predict::online::OnlinePredictor;
use ksgn_predict::pipeline::one_shot_builder;
use ksgn_synth::{camera_sweep, generate_scan, SceneStatistics, SynthConfig, SyntheticScan};
use ksgn_vocab::Setting;
use std::path::PathBuf;
use std::time::Instant;

/// What to measure.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    pub seed: u64,
    /// Objects per scene.
    pub sizes: Vec<usize>,
    /// libtorch thread counts.
    pub threads: Vec<usize>,
    /// Timed runs per (model, size, threads) after one warm-up.
    pub repeats: usize,
    /// Vertices per synthetic scan at the largest size (smaller scenes get proportionally fewer,
    /// at least 20k: point density of 3RScan-like rooms).
    pub vertices_per_object: usize,
    /// Frames of the online sweep.
    pub sweep_frames: usize,
    /// Where to write the PNG plot (`None`: no plot).
    pub plot: Option<PathBuf>,
}

impl Default for BenchOptions {
    fn default() -> Self {
        BenchOptions {
            seed: 0,
            sizes: vec![10, 20, 30, 50, 75, 100],
            threads: vec![1, 2],
            repeats: 15,
            vertices_per_object: 1500,
            sweep_frames: 20,
            plot: None,
        }
    }
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i]
}

fn synth_scan(n_objects: usize, vertices: usize, seed: u64) -> anyhow::Result<SyntheticScan> {
    let cfg = SynthConfig {
        target_vertices: vertices,
        min_objects: n_objects,
        max_objects: n_objects,
        ..SynthConfig::preset("default").expect("preset exists")
    };
    generate_scan(&SceneStatistics::embedded(), 0, seed, &cfg)
        .with_context(|| format!("synthetic scan of {n_objects} objects"))
}

fn points_of(scan: &SyntheticScan, idx: Option<&[usize]>) -> PointCloud {
    let all: Vec<usize>;
    let idx = match idx {
        Some(i) => i,
        None => {
            all = (0..scan.vertices.len()).collect();
            &all
        }
    };
    PointCloud::new(
        idx.iter().map(|&i| scan.vertices[i].position).collect(),
        None,
        idx.iter().map(|&i| scan.vertices[i].object_id as u32).collect(),
    )
}

/// A randomly initialised model (seeded) of `kind` with `quick` or `reference` sizes.
pub fn random_model(
    kind: ModelKind,
    reference: bool,
    setting: Setting,
    seed: u64,
) -> anyhow::Result<(tch::nn::VarStore, Box<dyn SceneGraphModel>)> {
    tch::manual_seed(seed as i64);
    let l = setting.labels();
    let (c, r) = (l.n_classes() as i64, l.n_predicates() as i64);
    let cfg = if reference { ModelConfig::reference(kind) } else { ModelConfig::quick(kind) };
    let kg = matches!(kind, ModelKind::Ksgn).then(|| {
        let mut kg = crate::model::random_kg(c, r, seed as i64);
        kg.setting = setting;
        kg
    });
    let vs = tch::nn::VarStore::new(tch::Device::Cpu);
    let m = build_model(&vs.root(), &cfg, c, r, 3, kg.as_ref()).with_context(|| format!("building {kind:?}"))?;
    Ok((vs, m))
}

/// One latency row.
#[derive(Debug, Clone, PartialEq)]
pub struct LatencyRow {
    pub model: &'static str,
    pub sizes: &'static str,
    pub threads: usize,
    pub n_objects: usize,
    pub n_edges: usize,
    pub n_points: usize,
    /// Preprocessing (one run, seconds).
    pub prep_s: f64,
    /// Model + graph building, seconds.
    pub p50_s: f64,
    pub p99_s: f64,
}

fn time_model(model: &dyn SceneGraphModel, prepared: &PreparedScan, repeats: usize) -> anyhow::Result<(f64, f64)> {
    let labels = Setting::O160R26.labels();
    let cfg = PredictConfig::default();
    predict_prepared(model, prepared, labels, &cfg)?; // warm-up
    let mut t = Vec::with_capacity(repeats);
    for _ in 0..repeats.max(1) {
        let t0 = Instant::now();
        predict_prepared(model, prepared, labels, &cfg)?;
        t.push(t0.elapsed().as_secs_f64());
    }
    t.sort_by(f64::total_cmp);
    Ok((percentile(&t, 0.5), percentile(&t, 0.99)))
}

/// Runs everything and returns the Markdown section.
pub fn run(opts: &BenchOptions) -> anyhow::Result<String> {
    let machine::Cpu { model: cpu, cores: nproc, .. } = machine::cpu();
    let labels = Setting::O160R26.labels();
    let prep = PrepConfig::default();
    let rows = latency_rows(opts, &prep)?;

    // KSGN one-shot on a 30-object scan, reference sizes, read-to-graph (prep included).
    let scan30 = synth_scan(30, 30 * opts.vertices_per_object, opts.seed)?;
    let points30 = points_of(&scan30, None);
    let mut one_shot = Vec::new();
    for &th in &opts.threads {
        tch::set_num_threads(th as i32);
        for (reference, name) in [(false, "quick"), (true, "reference")] {
            let (_vs, model) = random_model(ModelKind::Ksgn, reference, Setting::O160R26, opts.seed)?;
            let mut t = Vec::new();
            let mut edges = 0;
            for rep in 0..=opts.repeats.min(10) {
                let t0 = Instant::now();
                let prepared = one_shot_builder(&prep)?.build(&scan30.scan_id, &points30, &GroundTruth::NONE)?;
                predict_prepared(model.as_ref(), &prepared, labels, &PredictConfig::default())?;
                edges = prepared.sample.n_edges();
                if rep > 0 {
                    t.push(t0.elapsed().as_secs_f64());
                }
            }
            t.sort_by(f64::total_cmp);
            one_shot.push((name, th, edges, percentile(&t, 0.5), percentile(&t, 0.99)));
        }
    }

    let OnlineRates { frames, fps, fps_parts, fps_scratch, reused, encodings, split } =
        online_rates(opts, &scan30, &prep)?;
    let per_frame = |s: f64| s * 1e3 / frames.max(1) as f64;

    let plot_note = match &opts.plot {
        Some(path) => match plot(&rows, path) {
            Ok(text) => format!(
                "Plot: `{}` ({}).",
                path.display(),
                if text { "with labels" } else { "no fonts found: drawn without text" }
            ),
            Err(e) => format!("Plot not written: {e:#}."),
        },
        None => "Plot: not requested.".into(),
    };

    // Markdown.
    let mut s = String::new();
    s.push_str("## Inference latency and online frame rate (`ksgn-predict`)\n\n");
    s.push_str(&format!(
        "Machine: {cpu}, nproc = {nproc}. Seed {}. Randomly initialised models (`quick` layer sizes unless noted; \
         KSGN with a random external knowledge graph of the real O160R26 shapes). Synthetic rooms from `ksgn-synth`, \
         {} vertices per object (min 20k), P = {}, Pu = {}, edges: closest points within 0.5 m. Latency = model forward \
         + graph building on a prepared scene, {} timed runs after a warm-up; prep = one preprocessing run.\n\n",
        opts.seed, opts.vertices_per_object, prep.points_per_object, prep.points_per_union, opts.repeats
    ));
    s.push_str("| model | threads | objects | candidate edges | points | prep ms | p50 ms | p99 ms | p50 vs 1 thread |\n|---|---|---|---|---|---|---|---|---|\n");
    for r in &rows {
        let base =
            rows.iter().find(|b| b.model == r.model && b.n_objects == r.n_objects && b.threads == opts.threads[0]);
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {:.1} | {:.2} | {:.2} | {:.2}× |\n",
            r.model,
            r.threads,
            r.n_objects,
            r.n_edges,
            r.n_points,
            r.prep_s * 1e3,
            r.p50_s * 1e3,
            r.p99_s * 1e3,
            base.map_or(f64::NAN, |b| b.p50_s / r.p50_s)
        ));
    }
    s.push_str(&format!(
        "\n**KSGN one-shot on a 30-object scan** ({} points; preprocessing + model + graph, {} runs):\n\n| sizes | threads | candidate edges | p50 ms | p99 ms |\n|---|---|---|---|---|\n",
        points30.positions.len(),
        opts.repeats.min(10)
    ));
    for (name, th, e, p50, p99) in &one_shot {
        s.push_str(&format!("| {name} | {th} | {e} | {:.1} | {:.1} |\n", p50 * 1e3, p99 * 1e3));
    }
    s.push_str(&format!(
        "\n**Online mode** (KSGN quick, {} threads, {} frames of a camera sweep through the 30-object room, frames in memory): \
         **{fps:.1} frames per second** with part and encoding reuse ({} of {} object parts, {} of {} object and edge \
         encodings reused), {fps_parts:.1} with part reuse only (every object and edge encoded each frame): **{:.2}×**; \
         {fps_scratch:.1} recomputing every frame from scratch: **{:.2}×**. Per frame with both reuses: preprocessing \
         {:.2} ms (candidate-edge search not included), candidate edges {:.2} ms, encoders {:.2} ms, the rest of the model \
         and the graph {:.2} ms (uptime load at the section's end: {}).\n\n{plot_note}\n",
        opts.threads.last().unwrap_or(&1),
        frames,
        reused.0,
        reused.1,
        encodings.0,
        encodings.1,
        fps / fps_parts,
        fps / fps_scratch,
        per_frame(split[0]),
        per_frame(split[1]),
        per_frame(split[2]),
        per_frame(split[3]),
        machine::load_average()
    ));
    let reference_2_threads = one_shot.iter().find(|r| r.0 == "reference" && r.1 == 2).map(|r| r.3);
    s.push_str(&targets_markdown(reference_2_threads, fps));
    Ok(s)
}

/// Latency of every model on a prepared scan of each size, at each thread count.
fn latency_rows(opts: &BenchOptions, prep: &PrepConfig) -> anyhow::Result<Vec<LatencyRow>> {
    let mut rows: Vec<LatencyRow> = Vec::new();
    let bar = indicatif::ProgressBar::new((opts.sizes.len() * 3 * opts.threads.len()) as u64);
    bar.set_style(indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} {msg}").expect("template"));
    for &n in &opts.sizes {
        let scan = synth_scan(n, (n * opts.vertices_per_object).max(20_000), opts.seed)?;
        let points = points_of(&scan, None);
        let t0 = Instant::now();
        let prepared = one_shot_builder(prep)?.build(&scan.scan_id, &points, &GroundTruth::NONE)?;
        let prep_s = t0.elapsed().as_secs_f64();
        for kind in ModelKind::ALL {
            let (_vs, model) = random_model(kind, false, Setting::O160R26, opts.seed)?;
            for &th in &opts.threads {
                bar.set_message(format!("{} objects, {}, {th} thread(s)", n, kind.name()));
                tch::set_num_threads(th as i32);
                let (p50, p99) = time_model(model.as_ref(), &prepared, opts.repeats)?;
                rows.push(LatencyRow {
                    model: kind.name(),
                    sizes: "quick",
                    threads: th,
                    n_objects: prepared.sample.n_objects(),
                    n_edges: prepared.sample.n_edges(),
                    n_points: points.positions.len(),
                    prep_s,
                    p50_s: p50,
                    p99_s: p99,
                });
                bar.inc(1);
            }
        }
    }
    bar.finish_and_clear();
    Ok(rows)
}

/// Online mode's frame rates on a camera sweep of one scan: with part and encoding reuse, with
/// part reuse only, and from scratch; and how much was reused and where the time went.
struct OnlineRates {
    frames: usize,
    fps: f64,
    fps_parts: f64,
    fps_scratch: f64,
    /// (reused, total) object parts, and object and edge encodings.
    reused: (usize, usize),
    encodings: (usize, usize),
    /// Seconds summed over frames: prep without candidates, candidate edges, encoders, rest of the model.
    split: [f64; 4],
}

fn online_rates(opts: &BenchOptions, scan30: &SyntheticScan, prep: &PrepConfig) -> anyhow::Result<OnlineRates> {
    let labels = Setting::O160R26.labels();
    // Online frame rate on a sweep of the 30-object scan: with part reuse vs from scratch.
    tch::set_num_threads(*opts.threads.last().unwrap_or(&1) as i32);
    let sweep = camera_sweep(scan30, opts.sweep_frames);
    let frames: Vec<PointCloud> = sweep.iter().map(|idx| points_of(scan30, Some(idx))).collect();
    let (_vs, ksgn) = random_model(ModelKind::Ksgn, false, Setting::O160R26, opts.seed)?;
    let cfg = PredictConfig::default();
    // Online with part and encoding reuse, with part reuse only (what online mode did before it
    // reused encodings), and from scratch: the same frames, one after the other in this process.
    let mut online = OnlinePredictor::new(ksgn.as_ref(), labels, prep, &cfg)?;
    let t0 = Instant::now();
    let mut reused = (0, 0);
    let mut encodings = (0, 0);
    let mut split = [0.0f64; 4]; // prep without candidates, candidate edges, encoders, rest of the model
    for f in &frames {
        let u = online.update(&scan30.scan_id, f)?;
        reused.0 += u.stats.objects_reused;
        reused.1 += u.stats.objects_total;
        encodings.0 += u.encodings.objects_reused + u.encodings.edges_reused;
        encodings.1 += u.encodings.objects_total + u.encodings.edges_total;
        let s = [u.prep_s - u.candidate_edges_s, u.candidate_edges_s, u.encode_s, u.model_s];
        split.iter_mut().zip(s).for_each(|(a, b)| *a += b);
    }
    let online_s = t0.elapsed().as_secs_f64();
    let mut parts_only = OnlinePredictor::new(ksgn.as_ref(), labels, prep, &cfg)?.without_encoding_reuse();
    let t0 = Instant::now();
    for f in &frames {
        parts_only.update(&scan30.scan_id, f)?;
    }
    let parts_only_s = t0.elapsed().as_secs_f64();
    let t0 = Instant::now();
    for f in &frames {
        let p = SampleBuilder::new(prep)?.with_part_cache().build(&scan30.scan_id, f, &GroundTruth::NONE)?;
        if p.sample.n_objects() > 0 {
            predict_prepared(ksgn.as_ref(), &p, labels, &cfg)?;
        }
    }
    let scratch_s = t0.elapsed().as_secs_f64();
    Ok(OnlineRates {
        frames: frames.len(),
        fps: frames.len() as f64 / online_s,
        fps_parts: frames.len() as f64 / parts_only_s,
        fps_scratch: frames.len() as f64 / scratch_s,
        reused,
        encodings,
        split,
    })
}

/// The performance targets of this section, each against this run's figure: `reference`
/// = p50 seconds of the reference-width KSGN one-shot on the 30-object scan at 2 threads (`None`:
/// not measured at 2 threads), `online_fps` = the online mode's frame rate (quick widths).
pub fn targets_markdown(reference: Option<f64>, online_fps: f64) -> String {
    let met = |ok: bool| if ok { "yes" } else { "no" };
    let (frame, frame_met) = match reference {
        Some(t) => (format!("{:.1} ms", t * 1e3), met(t <= 0.100)),
        None => ("not measured (no 2-thread run)".to_string(), "–"),
    };
    format!(
        "\n**Against the performance targets** (this run's figures):\n\n| target | figure | met |\n|---|---|---|\n\
         | KSGN at reference widths, 30-object scan, 2 threads, preprocessing included: ≤ 100 ms per frame (the paper's 10 frames/s) | {frame} | {frame_met} |\n\
         | online mode, quick widths: ≥ 50 frames per second | {online_fps:.1} frames/s | {} |\n\
         | training step ≥ 1.5× the PyTorch reference at every cell (≥ 2× at size a), same allocator setting | {UNMEASURED} | – |\n\
         | inference ≥ 2× the PyTorch reference at every cell | {UNMEASURED} | – |\n\
         | the quick study ≥ 1.8× faster than its 713 s of 2026-12-15 (8 runs) | not comparable: the study's later protocol made the \
         quick study 24 runs at equal budgets on larger splits; its stage times are in `results/stages.json` | – |\n",
        met(online_fps >= 50.0)
    )
}

/// Why the reference-relative targets have no figure: a ratio needs the reference timed in the
/// same window, and its code is not on this machine (the dated medians are context only).
const UNMEASURED: &str = "not measured: the PyTorch reference (3DSSG `cvpr21` code) is not on this machine, so no \
     same-window ratio exists (this run's whole-model rows are in the model section, the dated reference medians \
     beside them as context)";

/// Draws p50 latency against objects per scene (one line per model, 1 thread). Returns whether
/// text could be drawn (with the font embedded in `ksgn-eval`; without it the plot has no labels).
pub fn plot(rows: &[LatencyRow], path: &std::path::Path) -> anyhow::Result<bool> {
    let text = ksgn_eval::plot::register_font().is_ok();
    ksgn_eval::plot::write_png(path, (800, 500), |root| draw(rows, root, text))?;
    Ok(text)
}

fn draw(
    rows: &[LatencyRow],
    root: plotters::drawing::DrawingArea<plotters::prelude::BitMapBackend<'_>, plotters::coord::Shift>,
    text: bool,
) -> std::result::Result<(), String> {
    use plotters::prelude::*;
    let e = |x: &dyn std::fmt::Display| x.to_string();
    let th = rows.iter().map(|r| r.threads).min().unwrap_or(1);
    let sel: Vec<&LatencyRow> = rows.iter().filter(|r| r.threads == th).collect();
    let max_x = sel.iter().map(|r| r.n_objects).max().unwrap_or(1) as f64;
    let max_y = sel.iter().map(|r| r.p50_s * 1e3).fold(0.0, f64::max).max(1e-3) * 1.1;
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let mut b = ChartBuilder::on(&root);
    b.margin(20).x_label_area_size(if text { 40 } else { 10 }).y_label_area_size(if text { 60 } else { 10 });
    if text {
        b.caption(format!("p50 inference latency vs objects per scene ({th} thread)"), ("sans-serif", 20));
    }
    let mut chart = b.build_cartesian_2d(0.0..max_x * 1.05, 0.0..max_y).map_err(|x| e(&x))?;
    let mut mesh = chart.configure_mesh();
    if text {
        mesh.x_desc("objects").y_desc("ms");
    } else {
        mesh.disable_x_mesh().disable_y_mesh().x_labels(0).y_labels(0);
    }
    mesh.draw().map_err(|x| e(&x))?;
    let colors = [RED, BLUE, GREEN];
    for (k, model) in ["SGPN", "SGFN", "KSGN"].iter().enumerate() {
        let pts: Vec<(f64, f64)> =
            sel.iter().filter(|r| r.model == *model).map(|r| (r.n_objects as f64, r.p50_s * 1e3)).collect();
        let series = chart.draw_series(LineSeries::new(pts.clone(), colors[k].stroke_width(2))).map_err(|x| e(&x))?;
        if text {
            series.label(*model).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colors[k]));
        }
        chart.draw_series(pts.iter().map(|&p| Circle::new(p, 3, colors[k].filled()))).map_err(|x| e(&x))?;
    }
    if text {
        chart.configure_series_labels().border_style(BLACK).background_style(WHITE).draw().map_err(|x| e(&x))?;
    }
    root.present().map_err(|x| e(&x))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn targets_are_stated_with_their_figures_met_or_not() {
        let missed = targets_markdown(Some(0.2889), 24.6);
        assert!(missed.contains("| 288.9 ms | no |") && missed.contains("| 24.6 frames/s | no |"), "{missed}");
        let met = targets_markdown(Some(0.1), 50.0);
        assert!(met.contains("| 100.0 ms | yes |") && met.contains("| 50.0 frames/s | yes |"), "{met}");
        let one_thread = targets_markdown(None, 51.0);
        assert!(one_thread.contains("| not measured (no 2-thread run) | – |"), "{one_thread}");
        // The reference-relative targets are listed, never with a ratio against another run.
        assert_eq!(missed.matches(UNMEASURED).count(), 2, "{missed}");
        assert!(missed.contains("the quick study ≥ 1.8× faster") && missed.contains("not comparable"), "{missed}");
    }
}

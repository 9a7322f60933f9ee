//! The training loop, independent of which model and which data pipeline feed it: a model
//! factory, the training and validation scans, an optional per-iteration scene sampler and a
//! validator are passed in. One scene (or sub-graph) per step.
//!
//! Determinism: every random draw of iteration `i` is seeded from `(seed, i)`: the scene order of
//! epoch `e` from `(seed, e)`, the sub-graph sampler's `ChaCha8Rng` and libtorch's generator
//! (dropout) from `(seed, i)`. A resumed run therefore needs only the iteration count, and its
//! results equal those of an uninterrupted run (same thread count). libtorch's generator is
//! process-global, so two loops running at once in one process (e.g. parallel tests) disturb each
//! other's dropout; the tests below serialise on a lock.

use crate::adam::Adam;
use crate::error::{Result, TrainError};
use indicatif::{ProgressBar, ProgressStyle};
use ksgn_model::{SceneBatch, SceneGraphModel};
use ksgn_run::checkpoint::{self, CheckpointKind, TrainState};
use ksgn_run::config::{ClassWeighting, OptimConfig, ValidationConfig};
use ksgn_run::metrics_log::{IterationLog, MetricsLog, MetricsRow, ITERATION_LOG};
use ksgn_vocab::SceneSample;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::borrow::Cow;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use tch::{nn, Device, Kind, Reduction, Tensor};

/// Builds the model's variables under the given path.
pub type ModelFactory<'a> = dyn Fn(&nn::Path) -> Result<Box<dyn SceneGraphModel>> + 'a;
/// Draws the training input of one iteration from a scan (sub-graph sampling).
pub type SceneSampler<'a> = dyn Fn(&SceneSample, &mut ChaCha8Rng) -> SceneSample + 'a;

/// Computes named validation metrics (in a fixed order) of a model on whole scans. Called in
/// eval mode under `no_grad`.
pub trait Validator {
    fn validate(&self, model: &dyn SceneGraphModel, scans: &[SceneSample]) -> Result<Vec<(String, f64)>>;
}

/// How a run shows its progress.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Progress {
    #[default]
    Hidden,
    /// A bar on the terminal.
    Bar,
    /// Plain lines on stderr, for a log file or a cluster job's output: at every validation and
    /// at most every [`PROGRESS_LINE_INTERVAL`] in between.
    Lines,
}

impl Progress {
    /// A bar when stderr is a terminal, lines otherwise; hidden unless `show`.
    pub fn auto(show: bool) -> Progress {
        use std::io::IsTerminal;
        match (show, std::io::stderr().is_terminal()) {
            (false, _) => Progress::Hidden,
            (true, true) => Progress::Bar,
            (true, false) => Progress::Lines,
        }
    }
}

/// The longest a log goes without a progress line while training.
pub const PROGRESS_LINE_INTERVAL: Duration = Duration::from_secs(30);

/// Controls besides the configuration.
#[derive(Debug, Clone)]
pub struct LoopHooks {
    /// Continue from the run directory's last checkpoint instead of refusing a non-empty run.
    pub resume: bool,
    /// Return (as if killed) after this many completed iterations, before any checkpoint of that
    /// iteration: simulates an interruption in tests.
    pub stop_after: Option<u64>,
    pub progress: Progress,
    /// Set (by a signal handler, see `ksgn_plumbing::interrupt`) to stop: the loop finishes its
    /// iteration, saves the last checkpoint and returns as interrupted.
    pub stop: Option<&'static AtomicBool>,
    /// With `resume`: a run that finished its (smaller) budget continues to `optim.iterations`.
    /// Iterations are seeded by their index, so the result equals a run trained with the larger
    /// budget from the start. A run that stopped early is not extended.
    pub extend: bool,
    /// What the run is: written into every checkpoint, and a resumed checkpoint must match it.
    /// `None` in tests of the loop alone (checkpoints then record only their layer shapes).
    pub identity: Option<checkpoint::RunIdentity>,
    /// Where the weights, optimizer state and batches live (the CPU by default).
    pub device: Device,
}

impl Default for LoopHooks {
    fn default() -> Self {
        LoopHooks {
            resume: false,
            stop_after: None,
            progress: Progress::default(),
            stop: None,
            extend: false,
            identity: None,
            device: Device::Cpu,
        }
    }
}

/// How a call of [`train_loop`] ended.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopOutcome {
    /// The state of the last checkpoint written (or resumed).
    pub state: TrainState,
    /// True if `stop_after` or `stop` interrupted the run (after `stop`, the last checkpoint
    /// holds the state).
    pub interrupted: bool,
}

/// splitmix64 of `(seed, stream, index)`: independent seeds per purpose and iteration.
pub fn derive_seed(seed: u64, stream: u64, index: u64) -> u64 {
    let mut z = seed ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ index.wrapping_mul(0xD1B5_4A32_D192_ED03);
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

const STREAM_ORDER: u64 = 1;
const STREAM_SAMPLER: u64 = 2;
const STREAM_TORCH: u64 = 3;
const STREAM_INIT: u64 = 4;

/// The training scan index of iteration `it` (epoch-wise shuffles).
pub fn scene_index(seed: u64, n_train: usize, it: u64, cache: &mut Option<(u64, Vec<usize>)>) -> usize {
    let epoch = it / n_train as u64;
    if cache.as_ref().map(|c| c.0) != Some(epoch) {
        let mut order: Vec<usize> = (0..n_train).collect();
        order.shuffle(&mut ChaCha8Rng::seed_from_u64(derive_seed(seed, STREAM_ORDER, epoch)));
        *cache = Some((epoch, order));
    }
    cache.as_ref().unwrap().1[(it % n_train as u64) as usize]
}

/// The references' object class weights (SGFN, docs/reference-implementations.md §3.5): `w_c =
/// (n_min + 1) / (n_c + 1)` with `n_c` the count of class `c` over the training scans. Shape
/// `[n_classes]`.
pub fn object_class_weights(train: &[SceneSample], n_classes: usize) -> Vec<f32> {
    let mut counts = vec![0u64; n_classes];
    for s in train {
        for &l in &s.object_labels {
            if (l as usize) < n_classes {
                counts[l as usize] += 1;
            }
        }
    }
    let n_min = counts.iter().copied().min().unwrap_or(0) as f32;
    counts.iter().map(|&n| (n_min + 1.0) / (n as f32 + 1.0)).collect()
}

/// The references' per-scene predicate weights (SGFN `DYNAMIC`): `w_r = 1 / (ln(n_r + 1) + 1)`
/// with `n_r` the positives of predicate `r` in this scene. `targets` `[E, R]` → `[R]`.
pub fn dynamic_predicate_weights(targets: &Tensor) -> Tensor {
    let n = targets.sum_dim_intlist([0i64].as_slice(), false, Kind::Float);
    ((n + 1.0).log() + 1.0).reciprocal()
}

/// The three losses of one scene: total = λ·L_obj + L_pred, L_obj (cross entropy over classes),
/// L_pred (per-predicate binary cross entropy, mean over E·R; zero for a scene without edges).
pub fn scene_losses(
    out: &ksgn_model::SceneOutput,
    batch: &SceneBatch,
    lambda_obj: f64,
    weighting: ClassWeighting,
    object_weights: Option<&Tensor>,
) -> (Tensor, Tensor, Tensor) {
    let l_obj = object_loss(&out.object_logits, batch, weighting, object_weights);
    let l_pred = predicate_loss(&out.predicate_logits, batch, weighting);
    let total = &l_obj * lambda_obj + &l_pred;
    (total, l_obj, l_pred)
}

/// L_obj of object logits `[N, C]`.
fn object_loss(logits: &Tensor, batch: &SceneBatch, weighting: ClassWeighting, weights: Option<&Tensor>) -> Tensor {
    let weights = if weighting == ClassWeighting::Reference { weights } else { None };
    logits.cross_entropy_loss::<&Tensor>(&batch.object_labels, weights, Reduction::Mean, -100, 0.0)
}

/// L_pred of predicate logits `[E, R]`.
fn predicate_loss(logits: &Tensor, batch: &SceneBatch, weighting: ClassWeighting) -> Tensor {
    if batch.n_edges() == 0 {
        return Tensor::zeros([], (Kind::Float, batch.object_labels.device()));
    }
    let w = (weighting == ClassWeighting::Reference)
        .then(|| dynamic_predicate_weights(&batch.predicate_targets).unsqueeze(0));
    logits.binary_cross_entropy_with_logits::<Tensor>(&batch.predicate_targets, w, None, Reduction::Mean)
}

/// The training forward pass: the output and the summed loss of the model's other supervised
/// readouts ([`SceneGraphModel::training_outputs`]; `None` without any), each `λ·L_obj` plus
/// `L_pred` when it has predicate logits, added in the model's order.
pub fn training_forward(
    model: &dyn SceneGraphModel,
    batch: &SceneBatch,
    lambda_obj: f64,
    weighting: ClassWeighting,
    object_weights: Option<&Tensor>,
) -> (ksgn_model::SceneOutput, Option<Tensor>) {
    let outputs = model.training_outputs(batch, true);
    let mut extra: Option<Tensor> = None;
    for readout in &outputs.auxiliary {
        let o = object_loss(&readout.object_logits, batch, weighting, object_weights) * lambda_obj;
        let sum = match extra {
            Some(sum) => sum + o,
            None => o,
        };
        extra = Some(match &readout.predicate_logits {
            Some(p) => sum + predicate_loss(p, batch, weighting),
            None => sum,
        });
    }
    (outputs.output, extra)
}

/// `1h 2m`, `3m 4s` or `5s`.
fn human_duration(secs: f64) -> String {
    let s = secs.max(0.0).round() as u64;
    match (s / 3600, (s % 3600) / 60, s % 60) {
        (0, 0, s) => format!("{s}s"),
        (0, m, s) => format!("{m}m {s}s"),
        (h, m, _) => format!("{h}h {m}m"),
    }
}

fn metric_higher_is_better(name: &str) -> bool {
    !name.contains("loss")
}

/// Trains in `run_dir` (metrics.csv, checkpoints/) until the iteration budget, early stopping or
/// `hooks.stop_after`. Validates (and checkpoints) every `validation.interval` iterations and at
/// the end.
#[allow(clippy::too_many_arguments)]
pub fn train_loop(
    run_dir: &Path,
    optim: &OptimConfig,
    validation: &ValidationConfig,
    seed: u64,
    train: &[SceneSample],
    val: &[SceneSample],
    n_classes: usize,
    factory: &ModelFactory,
    sampler: Option<&SceneSampler>,
    validator: &dyn Validator,
    hooks: &LoopHooks,
) -> Result<LoopOutcome> {
    if train.is_empty() {
        return Err(TrainError::NoTrainingScans);
    }
    ksgn_plumbing::create_dir_all(run_dir)?;
    let (mut vs, model) = initial_model(seed, factory, hooks.device)?;
    let mut adam = Adam::new(&vs, optim.learning_rate);
    let mut state = resume(run_dir, &mut vs, &mut adam, hooks)?;
    let log = MetricsLog::open(&run_dir.join("metrics.csv"), state.metrics_rows)?;
    let steps = IterationLog::open(&run_dir.join(ITERATION_LOG), state.iteration)?;
    if !budget_left(&mut state, optim, hooks, run_dir)? {
        return Ok(LoopOutcome { state, interrupted: false });
    }
    let object_weights = (optim.class_weighting == ClassWeighting::Reference)
        .then(|| Tensor::from_slice(&object_class_weights(train, n_classes)).to_device(hooks.device));
    let name = run_dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let bar = progress_bar(hooks.progress, optim.iterations, &name, state.iteration);
    let run = Loop {
        run_dir,
        optim,
        validation,
        seed,
        train,
        val,
        sampler,
        validator,
        hooks,
        model,
        vs,
        adam,
        object_weights,
        log,
        steps,
        bar,
        name,
        order_cache: None,
        sums: state.loss_sums,
        n_since_row: state.losses_since_row,
        started: Instant::now(),
        wall_at_start: state.wall_s,
        first_iteration: state.iteration,
        last_line: Instant::now(),
    };
    run.run(state)
}

/// The model's initial weights, seeded by the run's seed. On another device they are drawn on
/// the CPU and copied, as a CPU run draws them (a GPU's generator draws other numbers), so a run
/// starts from the same weights on every device (`scripts/device-check.sh`).
fn initial_model(
    seed: u64,
    factory: &ModelFactory,
    device: Device,
) -> Result<(nn::VarStore, Box<dyn SceneGraphModel>)> {
    tch::manual_seed(derive_seed(seed, STREAM_INIT, 0) as i64);
    let mut vs = nn::VarStore::new(device);
    let model = factory(&vs.root())?;
    if device != Device::Cpu {
        tch::manual_seed(derive_seed(seed, STREAM_INIT, 0) as i64);
        let cpu = nn::VarStore::new(Device::Cpu);
        let _ = factory(&cpu.root())?;
        tch::no_grad(|| vs.copy(&cpu))
            .map_err(|e| ksgn_run::RunError::torch("copying the CPU-initialised weights to the device", e))?;
    }
    Ok((vs, model))
}

/// The state to continue from: the last checkpoint's (weights and optimizer loaded) with
/// `hooks.resume`, a fresh one for an empty run directory; a run with a checkpoint and no
/// `resume` is refused.
fn resume(run_dir: &Path, vs: &mut nn::VarStore, adam: &mut Adam, hooks: &LoopHooks) -> Result<TrainState> {
    match checkpoint::current(run_dir, CheckpointKind::Last)? {
        Some(dir) if hooks.resume => {
            let st = checkpoint::read_state(&dir)?;
            checkpoint::load_weights(&dir, vs, hooks.identity.as_ref())?;
            adam.load(&dir.join(checkpoint::OPTIMIZER_FILE), st.adam_step)?;
            Ok(st)
        }
        Some(dir) => Err(TrainError::AlreadyTrained { run_dir: run_dir.to_path_buf(), checkpoint: dir }),
        None => Ok(TrainState::default()),
    }
}

/// Whether iterations are left to train: a run that finished a smaller budget is extended
/// (`hooks.extend`) or refused; one that stopped early or reached the budget is done.
fn budget_left(state: &mut TrainState, optim: &OptimConfig, hooks: &LoopHooks, run_dir: &Path) -> Result<bool> {
    if state.finished && !state.stopped_early && state.iteration < optim.iterations {
        if !hooks.extend {
            return Err(TrainError::FinishedShort {
                run_dir: run_dir.to_path_buf(),
                iterations: state.iteration,
                requested: optim.iterations,
            });
        }
        state.finished = false;
    }
    Ok(!(state.finished || state.iteration >= optim.iterations))
}

fn progress_bar(progress: Progress, iterations: u64, name: &str, position: u64) -> ProgressBar {
    let bar = if progress == Progress::Bar { ProgressBar::new(iterations) } else { ProgressBar::hidden() };
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg} ETA {eta}")
            .expect("static template")
            .progress_chars("=> "),
    );
    bar.set_prefix(name.to_string());
    bar.set_position(position);
    bar
}

/// Early stopping and the best checkpoint after a validation of `value`: whether it is a new
/// best (the best checkpoint is then written); sets `stopped_early` after `patience`
/// validations without one (never at the last iteration) and `finished`.
fn record_validation(state: &mut TrainState, validation: &ValidationConfig, value: f64, last: bool) -> bool {
    let better = match state.best_value {
        None => true,
        Some(b) if metric_higher_is_better(&validation.best_metric) => value > b,
        Some(b) => value < b,
    };
    if better {
        state.best_value = Some(value);
        state.best_iteration = Some(state.iteration);
        state.validations_since_best = 0;
    } else {
        state.validations_since_best += 1;
    }
    if let Some(p) = validation.patience {
        if state.validations_since_best >= p && !last {
            state.stopped_early = true;
        }
    }
    state.finished = last || state.stopped_early;
    better
}

/// One call of [`train_loop`] once the model, optimizer and state are ready.
struct Loop<'a> {
    run_dir: &'a Path,
    optim: &'a OptimConfig,
    validation: &'a ValidationConfig,
    seed: u64,
    train: &'a [SceneSample],
    val: &'a [SceneSample],
    sampler: Option<&'a SceneSampler<'a>>,
    validator: &'a dyn Validator,
    hooks: &'a LoopHooks,
    model: Box<dyn SceneGraphModel>,
    vs: nn::VarStore,
    adam: Adam,
    object_weights: Option<Tensor>,
    log: MetricsLog,
    steps: IterationLog,
    bar: ProgressBar,
    name: String,
    order_cache: Option<(u64, Vec<usize>)>,
    /// Loss sums (total, object, predicate) and iterations since the last `metrics.csv` row.
    sums: [f64; 3],
    n_since_row: u64,
    started: Instant,
    wall_at_start: f64,
    first_iteration: u64,
    last_line: Instant,
}

impl Loop<'_> {
    fn run(mut self, mut state: TrainState) -> Result<LoopOutcome> {
        let interval = self.validation.interval.max(1);
        while state.iteration < self.optim.iterations {
            self.step(state.iteration)?;
            state.iteration += 1;
            self.bar.inc(1);
            if self.hooks.stop_after == Some(state.iteration) {
                self.bar.abandon();
                return Ok(LoopOutcome { state, interrupted: true });
            }
            let last = state.iteration == self.optim.iterations;
            let validating = state.iteration.is_multiple_of(interval) || last;
            let stop = self.hooks.stop.is_some_and(|f| f.load(Ordering::SeqCst));
            let every = self.validation.checkpoint_interval;
            if !validating && (stop || every.is_some_and(|c| state.iteration.is_multiple_of(c.max(1)))) {
                self.checkpoint_between_validations(&mut state)?;
            }
            if self.hooks.progress == Progress::Lines
                && !validating
                && self.last_line.elapsed() >= PROGRESS_LINE_INTERVAL
            {
                self.progress_line(state.iteration, self.sums[0] / self.n_since_row.max(1) as f64, &state.last_metrics);
                self.last_line = Instant::now();
            }
            if validating && self.validate(&mut state, last)? {
                break;
            }
            if stop {
                // Saved above: by the validation's checkpoint or the one between validations.
                self.bar.abandon();
                return Ok(LoopOutcome { state, interrupted: true });
            }
        }
        self.bar.finish_and_clear();
        Ok(LoopOutcome { state, interrupted: false })
    }

    /// Training wall time so far, over every invocation of the run.
    fn wall(&self) -> f64 {
        self.wall_at_start + self.started.elapsed().as_secs_f64()
    }

    /// Iteration `it`: its scene (or sub-graph), forward, losses, one Adam step, the iteration
    /// log. A scene without objects is skipped (the iteration still counts).
    fn step(&mut self, it: u64) -> Result<()> {
        let scan = &self.train[scene_index(self.seed, self.train.len(), it, &mut self.order_cache)];
        let mut rng = ChaCha8Rng::seed_from_u64(derive_seed(self.seed, STREAM_SAMPLER, it));
        let sample: Cow<SceneSample> = match self.sampler {
            Some(f) => Cow::Owned(f(scan, &mut rng)),
            None => Cow::Borrowed(scan),
        };
        if sample.n_objects() == 0 {
            return Ok(());
        }
        sample.check_shapes().map_err(|msg| TrainError::BadSample { scan_id: sample.scan_id.clone(), msg })?;
        tch::manual_seed(derive_seed(self.seed, STREAM_TORCH, it) as i64);
        let batch = SceneBatch::from_sample(&sample, self.hooks.device);
        let (lambda, weighting, weights) =
            (self.optim.lambda_obj, self.optim.class_weighting, self.object_weights.as_ref());
        let (out, deep) = training_forward(self.model.as_ref(), &batch, lambda, weighting, weights);
        let (total, l_obj, l_pred) = scene_losses(&out, &batch, lambda, weighting, weights);
        let total = match deep {
            Some(deep) => total + deep,
            None => total,
        };
        let loss = total.double_value(&[]);
        if !loss.is_finite() {
            self.bar.abandon();
            return Err(TrainError::NonFiniteLoss { iteration: it + 1, scan_id: sample.scan_id.clone(), loss });
        }
        self.adam.zero_grad();
        total.backward();
        self.adam.step();
        let losses = [loss, l_obj.double_value(&[]), l_pred.double_value(&[])];
        for (sum, l) in self.sums.iter_mut().zip(losses) {
            *sum += l;
        }
        self.n_since_row += 1;
        let wall = self.wall();
        self.steps.iteration(it + 1, losses, wall)?;
        if self.n_since_row % 10 == 1 {
            self.bar.set_message(format!("loss {:.4}", self.sums[0] / self.n_since_row as f64));
        }
        Ok(())
    }

    /// A checkpoint between validations: the loss sums make its resume exact.
    fn checkpoint_between_validations(&mut self, state: &mut TrainState) -> Result<()> {
        state.adam_step = self.adam.step;
        state.wall_s = self.wall();
        state.loss_sums = self.sums;
        state.losses_since_row = self.n_since_row;
        self.steps.sync()?;
        let identity = self.hooks.identity.as_ref();
        checkpoint::save(self.run_dir, CheckpointKind::Last, &self.vs, Some(&self.adam), state, identity)?;
        Ok(())
    }

    /// A validation: the `metrics.csv` row, the best and last checkpoints, early stopping.
    /// Returns whether the run stopped early.
    fn validate(&mut self, state: &mut TrainState, last: bool) -> Result<bool> {
        let metrics = tch::no_grad(|| self.validator.validate(self.model.as_ref(), self.val))?;
        let wall_s = self.wall();
        let denom = self.n_since_row.max(1) as f64;
        let train_loss = [self.sums[0] / denom, self.sums[1] / denom, self.sums[2] / denom];
        self.log.append(&MetricsRow {
            iteration: state.iteration,
            epoch: state.iteration as f64 / self.train.len() as f64,
            train_loss,
            metrics: metrics.clone(),
            wall_s,
        })?;
        self.steps.validation(state.iteration, &metrics, wall_s)?;
        self.sums = [0.0; 3];
        self.n_since_row = 0;
        state.loss_sums = [0.0; 3];
        state.losses_since_row = 0;
        let best_metric = &self.validation.best_metric;
        let value = metrics.iter().find(|(k, _)| k == best_metric).map(|(_, v)| *v).ok_or_else(|| {
            TrainError::UnknownMetric {
                name: best_metric.clone(),
                available: metrics.iter().map(|(k, _)| k.as_str()).collect::<Vec<_>>().join(", "),
            }
        })?;
        state.metrics_rows = self.log.rows();
        state.adam_step = self.adam.step;
        state.wall_s = wall_s;
        state.last_metrics = metrics;
        let better = record_validation(state, self.validation, value, last);
        self.steps.sync()?;
        let identity = self.hooks.identity.as_ref();
        if better {
            checkpoint::save(self.run_dir, CheckpointKind::Best, &self.vs, None, state, identity)?;
        }
        checkpoint::save(self.run_dir, CheckpointKind::Last, &self.vs, Some(&self.adam), state, identity)?;
        self.bar.set_message(format!("loss {:.4} val {} {:.4}", train_loss[0], best_metric, value));
        if self.hooks.progress == Progress::Lines {
            self.progress_line(state.iteration, train_loss[0], &state.last_metrics);
            self.last_line = Instant::now();
        }
        Ok(state.stopped_early)
    }

    /// A plain progress line (Progress::Lines), e.g. `[train] sgfn-seed1 1200/4000 (30.0 %) loss
    /// 0.8123 | 41.2 it/s | ETA 1m 8s | last validation re 0.3120`.
    fn progress_line(&self, iteration: u64, loss: f64, last: &[(String, f64)]) {
        let secs = self.started.elapsed().as_secs_f64();
        let rate = (iteration - self.first_iteration) as f64 / secs.max(1e-9);
        let eta = (self.optim.iterations - iteration) as f64 / rate.max(1e-9);
        let validated = last
            .iter()
            .find(|(k, _)| *k == self.validation.best_metric)
            .map_or(String::new(), |(k, v)| format!(" | last validation {k} {v:.4}"));
        eprintln!(
            "[train] {} {iteration}/{} ({:.1} %) loss {loss:.4} | {rate:.1} it/s | ETA {}{validated}",
            self.name,
            self.optim.iterations,
            100.0 * iteration as f64 / self.optim.iterations as f64,
            human_duration(eta)
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{random_scene, TinyModel};

    use crate::testing::torch_lock;

    const C: usize = 5;
    const R: usize = 4;

    /// KSGN with deep supervision: the training loss is the output's plus `λ·L_obj` of the
    /// initial readout plus `λ·L_obj + L_pred` of every step before the last, computed here by
    /// hand from the model's three auxiliary readouts; without it (and for other models) there
    /// is no extra term.
    #[test]
    fn deep_supervision_adds_the_loss_of_every_bridge_readout() {
        use ksgn_model::ksgn::Config;
        let _g = torch_lock();
        let sample = random_scene("deep", 5, C, R, 3);
        let batch = SceneBatch::from_sample(&sample, Device::Cpu);
        let (lambda, w) = (0.5, ClassWeighting::None);
        for deep in [false, true] {
            tch::manual_seed(4);
            let vs = nn::VarStore::new(Device::Cpu);
            let cfg = Config {
                point_widths: vec![8, 16],
                point_dim: 16,
                hidden: 16,
                steps: 3,
                kg_mode: ksgn_model::KgMode::None,
                deep_supervision: deep,
                ..Config::default()
            };
            let m =
                ksgn_model::build_model(&vs.root(), &ksgn_model::ModelConfig::Ksgn(cfg), C as i64, R as i64, 3, None)
                    .unwrap();
            // No dropout: the forward passes below see the same network.
            let (out, extra) = training_forward(m.as_ref(), &batch, lambda, w, None);
            let plain = m.forward_t(&batch, true);
            assert!(out.object_logits.allclose(&plain.object_logits, 1e-6, 1e-6, false));
            assert_eq!(extra.is_some(), deep);
            let Some(extra) = extra else { continue };
            let aux = m.training_outputs(&batch, true).auxiliary;
            assert_eq!(aux.len(), 3);
            let mut by_hand = object_loss(&aux[0].object_logits, &batch, w, None) * lambda;
            for a in &aux[1..] {
                let o = object_loss(&a.object_logits, &batch, w, None);
                by_hand = by_hand + o * lambda + predicate_loss(a.predicate_logits.as_ref().unwrap(), &batch, w);
            }
            let (a, b) = (extra.double_value(&[]), by_hand.double_value(&[]));
            assert!(a > 0.0 && (a - b).abs() < 1e-6, "{a} vs {b}");
        }
        // Other models have no deep supervision.
        let vs = nn::VarStore::new(Device::Cpu);
        let tiny = TinyModel::new(&vs.root(), C, R);
        assert!(training_forward(&tiny, &batch, lambda, w, None).1.is_none());
    }

    /// Object accuracy and exact-set edge accuracy, enough to compare runs.
    struct SimpleValidator;
    impl Validator for SimpleValidator {
        fn validate(&self, model: &dyn SceneGraphModel, scans: &[SceneSample]) -> Result<Vec<(String, f64)>> {
            let (mut obj_ok, mut n_obj, mut edge_ok, mut n_edge, mut loss) = (0i64, 0i64, 0i64, 0i64, 0f64);
            for s in scans {
                let b = SceneBatch::from_sample(s, Device::Cpu);
                let out = model.forward_t(&b, false);
                obj_ok +=
                    out.object_logits.argmax(1, false).eq_tensor(&b.object_labels).sum(Kind::Int64).int64_value(&[]);
                n_obj += s.n_objects() as i64;
                let pred = out.predicate_logits.sigmoid().ge(0.5).to_kind(Kind::Float);
                let same = pred.eq_tensor(&b.predicate_targets).all_dim(1, false);
                edge_ok += same.sum(Kind::Int64).int64_value(&[]);
                n_edge += s.n_edges() as i64;
                loss += scene_losses(&out, &b, 0.5, ClassWeighting::None, None).0.double_value(&[]);
            }
            Ok(vec![
                ("obj_acc".into(), obj_ok as f64 / n_obj as f64),
                ("re".into(), edge_ok as f64 / n_edge.max(1) as f64),
                ("val_loss".into(), loss / scans.len() as f64),
            ])
        }
    }

    fn data() -> (Vec<SceneSample>, Vec<SceneSample>) {
        let train = (0..6).map(|i| random_scene(&format!("train-{i}"), 3 + i % 3, C, R, i as u64)).collect();
        let val = (0..2).map(|i| random_scene(&format!("val-{i}"), 4, C, R, 100 + i as u64)).collect();
        (train, val)
    }

    fn factory() -> Box<ModelFactory<'static>> {
        Box::new(|p: &nn::Path| Ok(Box::new(TinyModel::new(p, C, R)) as Box<dyn SceneGraphModel>))
    }

    /// Drops two random objects (with their edges): exercises the per-iteration sampler RNG.
    fn drop_objects(s: &SceneSample, rng: &mut ChaCha8Rng) -> SceneSample {
        use rand::Rng;
        let n = s.n_objects();
        let keep: Vec<usize> = (0..n).filter(|_| rng.gen_bool(0.8)).collect();
        let keep = if keep.is_empty() { vec![0] } else { keep };
        let mut sub = crate::testing::random_scene(&s.scan_id, keep.len(), C, R, 0);
        for (new, &old) in keep.iter().enumerate() {
            sub.object_labels[new] = s.object_labels[old];
            sub.object_context[new * 11..(new + 1) * 11].copy_from_slice(&s.object_context[old * 11..(old + 1) * 11]);
        }
        sub
    }

    fn optim(iterations: u64) -> OptimConfig {
        OptimConfig { iterations, learning_rate: 0.01, lambda_obj: 0.5, class_weighting: ClassWeighting::Reference }
    }

    fn validation() -> ValidationConfig {
        ValidationConfig { interval: 10, ..ValidationConfig::default() }
    }

    fn strip_wall(path: &Path) -> Vec<Vec<f64>> {
        let (_, rows) = ksgn_run::metrics_log::read_metrics_csv(path).unwrap();
        rows.into_iter()
            .map(|mut r| {
                r.pop();
                r
            })
            .collect()
    }

    /// Interrupt at 27 (between checkpoints 20 and 30), leave a stray row as a kill between the
    /// row and its checkpoint would, resume: final metrics, best checkpoint and metrics.csv equal
    /// the uninterrupted run's.
    #[test]
    fn resume_after_interruption_equals_uninterrupted_run() {
        let _guard = torch_lock();
        let (train, val) = data();
        let f = factory();
        let sampler: &SceneSampler = &drop_objects;
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a"), dir.path().join("b"));
        let run = |dir: &Path, hooks: &LoopHooks| {
            train_loop(dir, &optim(45), &validation(), 7, &train, &val, C, &*f, Some(sampler), &SimpleValidator, hooks)
        };
        let full = run(&a, &LoopHooks::default()).unwrap();
        assert!(full.state.finished && !full.interrupted);
        assert_eq!(full.state.iteration, 45);
        assert_eq!(full.state.metrics_rows, 5, "rows at 10, 20, 30, 40, 45");

        let hooks = LoopHooks { stop_after: Some(27), ..Default::default() };
        let cut = run(&b, &hooks).unwrap();
        assert!(cut.interrupted);
        {
            use std::io::Write;
            let mut m = std::fs::OpenOptions::new().append(true).open(b.join("metrics.csv")).unwrap();
            m.write_all(b"30,5.0,1,1,1,0,0,0,9.9\n").unwrap();
        }
        let no_resume = run(&b, &LoopHooks::default());
        assert!(no_resume.is_err(), "an existing run is not overwritten without --resume");
        let resumed = run(&b, &LoopHooks { resume: true, ..Default::default() }).unwrap();
        assert_eq!(resumed.state.last_metrics, full.state.last_metrics);
        assert_eq!(resumed.state.best_value, full.state.best_value);
        assert_eq!(resumed.state.best_iteration, full.state.best_iteration);
        assert_eq!(resumed.state.adam_step, full.state.adam_step);
        assert_eq!(strip_wall(&b.join("metrics.csv")), strip_wall(&a.join("metrics.csv")));
        let wa = Tensor::read_safetensors(
            checkpoint::current(&a, CheckpointKind::Best).unwrap().unwrap().join("weights.safetensors"),
        )
        .unwrap();
        let wb: std::collections::HashMap<_, _> = Tensor::read_safetensors(
            checkpoint::current(&b, CheckpointKind::Best).unwrap().unwrap().join("weights.safetensors"),
        )
        .unwrap()
        .into_iter()
        .collect();
        for (name, t) in wa {
            assert!(t.equal(&wb[&name]), "{name}");
        }
        // a finished run resumes as a no-op
        let again = run(&b, &LoopHooks { resume: true, ..Default::default() }).unwrap();
        assert_eq!(again.state, resumed.state);
        assert_eq!(ksgn_run::metrics_log::read_metrics_csv(&b.join("metrics.csv")).unwrap().1.len(), 5);
    }

    /// `train.jsonl` without its wall-clock times.
    fn strip_wall_jsonl(path: &Path) -> Vec<serde_json::Value> {
        std::fs::read_to_string(path)
            .unwrap()
            .lines()
            .map(|l| {
                let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
                v.as_object_mut().unwrap().remove("wall_s");
                v
            })
            .collect()
    }

    /// A stop request (Ctrl-C) saves a checkpoint between validations at once; a kill after a
    /// `checkpoint_interval` checkpoint loses only the iterations since; both resume to exactly
    /// the uninterrupted run: metrics.csv, train.jsonl (one line per iteration and validation)
    /// and the last weights.
    #[test]
    fn checkpoints_between_validations_resume_exactly() {
        let _guard = torch_lock();
        let (train, val) = data();
        let f = factory();
        let dir = tempfile::tempdir().unwrap();
        let every7 = ValidationConfig { checkpoint_interval: Some(7), ..validation() };
        let run = |dir: &Path, hooks: &LoopHooks| {
            train_loop(dir, &optim(25), &every7, 3, &train, &val, C, &*f, None, &SimpleValidator, hooks)
        };
        let full_dir = dir.path().join("full");
        let full = run(&full_dir, &LoopHooks::default()).unwrap();
        let lines = strip_wall_jsonl(&full_dir.join(ITERATION_LOG));
        assert_eq!(lines.len(), 25 + 3, "25 iterations and validations at 10, 20, 25");
        // columns: iteration, epoch, 3 losses, then obj_acc, re, val_loss (6 decimals)
        let re = strip_wall(&full_dir.join("metrics.csv"))[0][6];
        assert!((lines[10]["validation"]["re"].as_f64().unwrap() - re).abs() < 1e-6, "{}", lines[10]);

        // Ctrl-C before the first iteration ends: stopped and saved at iteration 1.
        let stopped = dir.path().join("stopped");
        let flag: &'static AtomicBool = Box::leak(Box::new(AtomicBool::new(true)));
        let cut = run(&stopped, &LoopHooks { stop: Some(flag), ..Default::default() }).unwrap();
        assert!(cut.interrupted);
        let saved =
            checkpoint::read_state(&checkpoint::current(&stopped, CheckpointKind::Last).unwrap().unwrap()).unwrap();
        assert_eq!((saved.iteration, saved.losses_since_row), (1, 1));
        flag.store(false, Ordering::SeqCst);
        // Killed at 16: the checkpoint of 14 (every 7) holds it.
        let killed = run(&stopped, &LoopHooks { resume: true, stop_after: Some(16), ..Default::default() }).unwrap();
        assert!(killed.interrupted);
        let saved =
            checkpoint::read_state(&checkpoint::current(&stopped, CheckpointKind::Last).unwrap().unwrap()).unwrap();
        assert_eq!(saved.iteration, 14);
        let resumed = run(&stopped, &LoopHooks { resume: true, ..Default::default() }).unwrap();
        assert_eq!(resumed.state.last_metrics, full.state.last_metrics);
        assert_eq!(strip_wall(&stopped.join("metrics.csv")), strip_wall(&full_dir.join("metrics.csv")));
        assert_eq!(strip_wall_jsonl(&stopped.join(ITERATION_LOG)), lines);
        let weights = |d: &Path| -> std::collections::BTreeMap<String, Tensor> {
            let last = checkpoint::current(d, CheckpointKind::Last).unwrap().unwrap();
            Tensor::read_safetensors(last.join("weights.safetensors")).unwrap().into_iter().collect()
        };
        let (a, b) = (weights(&full_dir), weights(&stopped));
        assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
        for (name, t) in &a {
            assert!(t.equal(&b[name]), "{name}");
        }
    }

    /// A different seed gives a different run (the seed reaches every random choice).
    #[test]
    fn training_learns_and_depends_on_seed() {
        let _guard = torch_lock();
        let (train, val) = data();
        let f = factory();
        let dir = tempfile::tempdir().unwrap();
        let run = |name: &str, seed| {
            train_loop(
                &dir.path().join(name),
                &optim(120),
                &validation(),
                seed,
                &train,
                &val,
                C,
                &*f,
                None,
                &SimpleValidator,
                &LoopHooks::default(),
            )
            .unwrap()
        };
        let (x, y) = (run("x", 1), run("y", 2));
        assert_ne!(x.state.last_metrics, y.state.last_metrics);
        let (_, rows) = ksgn_run::metrics_log::read_metrics_csv(&dir.path().join("x/metrics.csv")).unwrap();
        assert_eq!(rows.len(), 12);
        assert!(
            rows.last().unwrap()[2] < rows[0][2],
            "training loss falls: {} -> {}",
            rows[0][2],
            rows.last().unwrap()[2]
        );
    }

    #[test]
    fn nan_loss_names_iteration_and_scan() {
        let _guard = torch_lock();
        let (mut train, val) = data();
        train[3].object_context[0] = f32::NAN;
        let bad_at = (0..6u64).find(|&it| scene_index(5, train.len(), it, &mut None) == 3).unwrap() + 1;
        let f = factory();
        let dir = tempfile::tempdir().unwrap();
        let err = train_loop(
            dir.path(),
            &optim(20),
            &validation(),
            5,
            &train,
            &val,
            C,
            &*f,
            None,
            &SimpleValidator,
            &LoopHooks::default(),
        )
        .unwrap_err();
        match &err {
            TrainError::NonFiniteLoss { iteration, scan_id, .. } => {
                assert_eq!((*iteration, scan_id.as_str()), (bad_at, "train-3"));
            }
            other => panic!("unexpected error {other}"),
        }
        let msg = err.to_string();
        assert!(msg.contains(&format!("iteration {bad_at}")) && msg.contains("train-3"), "{msg}");
    }

    #[test]
    fn early_stopping_and_unknown_metric() {
        let _guard = torch_lock();
        let (train, val) = data();
        let f = factory();
        let dir = tempfile::tempdir().unwrap();
        let v = ValidationConfig {
            interval: 2,
            best_metric: "val_loss".into(),
            patience: Some(1),
            checkpoint_interval: None,
        };
        let o = OptimConfig { learning_rate: 0.5, ..optim(400) };
        let out = train_loop(
            &dir.path().join("es"),
            &o,
            &v,
            3,
            &train,
            &val,
            C,
            &*f,
            None,
            &SimpleValidator,
            &LoopHooks::default(),
        )
        .unwrap();
        assert!(out.state.stopped_early && out.state.finished && out.state.iteration < 400, "{:?}", out.state);
        let bad = ValidationConfig { best_metric: "no_such".into(), ..validation() };
        let err = train_loop(
            &dir.path().join("um"),
            &optim(10),
            &bad,
            3,
            &train,
            &val,
            C,
            &*f,
            None,
            &SimpleValidator,
            &LoopHooks::default(),
        )
        .unwrap_err();
        assert!(matches!(err, TrainError::UnknownMetric { .. }), "{err}");
    }

    fn identity(setting: ksgn_vocab::Setting) -> checkpoint::RunIdentity {
        checkpoint::RunIdentity {
            model: ksgn_model::ModelKind::Sgfn,
            setting,
            label_set: checkpoint::label_set_hash(setting),
            knowledge_graph: None,
        }
    }

    /// A resume checks the checkpoint against the run (its recorded identity, then every tensor's
    /// shape), and a finished run given more iterations without `extend` is refused.
    #[test]
    fn resume_refuses_another_run_and_a_short_finished_run() {
        use ksgn_vocab::Setting;
        let _guard = torch_lock();
        let (train, val) = data();
        let dir = tempfile::tempdir().unwrap();
        let run_dir = dir.path().join("r");
        let run = |iterations, f: &ModelFactory, hooks: &LoopHooks| {
            let o = optim(iterations);
            train_loop(&run_dir, &o, &validation(), 7, &train, &val, C, f, None, &SimpleValidator, hooks)
        };
        let hooks = LoopHooks { identity: Some(identity(Setting::O27R7)), ..Default::default() };
        run(10, &*factory(), &hooks).unwrap();
        let meta = checkpoint::read_meta(&checkpoint::current(&run_dir, CheckpointKind::Last).unwrap().unwrap());
        assert_eq!(meta.unwrap().unwrap().run, hooks.identity);

        let resume = LoopHooks { resume: true, ..hooks.clone() };
        let err = run(20, &*factory(), &resume).unwrap_err();
        assert!(matches!(err, TrainError::FinishedShort { iterations: 10, requested: 20, .. }), "{err}");
        assert!(err.to_string().contains("--extend"), "{err}");
        let extended = run(20, &*factory(), &LoopHooks { extend: true, ..resume.clone() }).unwrap();
        assert_eq!(extended.state.iteration, 20);

        let other = LoopHooks { identity: Some(identity(Setting::O160R26)), ..resume.clone() };
        let err = run(20, &*factory(), &other).unwrap_err().to_string();
        assert!(err.contains("setting o27r7, the run expects o160r26") && err.contains("checkpoints/last-"), "{err}");

        let wider: Box<ModelFactory> =
            Box::new(|p: &nn::Path| Ok(Box::new(TinyModel::new(p, C + 1, R)) as Box<dyn SceneGraphModel>));
        let err = run(20, &*wider, &resume).unwrap_err();
        assert!(matches!(err, TrainError::Run(ksgn_run::RunError::TensorShape { .. })), "{err}");
        assert!(err.to_string().contains("the model expects"), "{err}");
    }
}

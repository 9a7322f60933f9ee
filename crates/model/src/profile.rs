//! Wall time per model component, for the benchmark's training-step profile. Off unless a
//! caller runs the forward inside [`record`]; then every [`Span`] of the forward adds its
//! seconds to its component. On the CPU every libtorch op returns when its result is computed,
//! so the wall time of a stretch of ops is their cost (on a GPU it would be the launch time).
//! The spans change no computation: the same ops run in the same order with or without them.

use std::cell::RefCell;
use std::time::Instant;

/// The components the models' forward passes are split into.
pub const POINTNETS: &str = "PointNets";
/// Input projections and non-point encoders (KSGN's `se_proj`/`sp_proj`, SGFN's descriptor MLP).
pub const ENCODERS: &str = "other encoders";
pub const MESSAGE_PASSING: &str = "message passing";
/// KSGN's commonsense nodes: their initial states, bridges, KG messages, CE/CP updates.
pub const KNOWLEDGE_GRAPH: &str = "knowledge-graph steps";
pub const READOUT: &str = "readout";

thread_local! {
    static SECONDS: RefCell<Option<Vec<(&'static str, f64)>>> = const { RefCell::new(None) };
}

/// Runs `f` with the spans on and returns its result with the seconds per component (in order
/// of first appearance). Nested calls are not supported: the inner one takes the spans.
pub fn record<T>(f: impl FnOnce() -> T) -> (T, Vec<(&'static str, f64)>) {
    SECONDS.with(|s| *s.borrow_mut() = Some(Vec::new()));
    let out = f();
    let secs = SECONDS.with(|s| s.borrow_mut().take()).unwrap_or_default();
    (out, secs)
}

/// One timed stretch of a forward pass; [`Span::end`] adds it to its component. Costs one
/// thread-local read when no [`record`] is running.
#[must_use]
pub struct Span {
    component: &'static str,
    start: Option<Instant>,
}

impl Span {
    pub fn start(component: &'static str) -> Span {
        let on = SECONDS.with(|s| s.borrow().is_some());
        Span { component, start: on.then(Instant::now) }
    }

    pub fn end(self) {
        let Some(t0) = self.start else { return };
        let dt = t0.elapsed().as_secs_f64();
        SECONDS.with(|s| {
            if let Some(v) = s.borrow_mut().as_mut() {
                match v.iter_mut().find(|(c, _)| *c == self.component) {
                    Some((_, total)) => *total += dt,
                    None => v.push((self.component, dt)),
                }
            }
        });
    }
}

/// Runs `f` as one span of `component`.
pub fn span<T>(component: &'static str, f: impl FnOnce() -> T) -> T {
    let s = Span::start(component);
    let out = f();
    s.end();
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spans_add_up_per_component_only_inside_record() {
        span(READOUT, || ()); // outside: nothing recorded, nothing kept
        let (v, secs) = record(|| {
            span(POINTNETS, || std::thread::sleep(std::time::Duration::from_millis(2)));
            span(READOUT, || ());
            span(POINTNETS, || std::thread::sleep(std::time::Duration::from_millis(2)));
            7
        });
        assert_eq!(v, 7);
        assert_eq!(secs.iter().map(|s| s.0).collect::<Vec<_>>(), [POINTNETS, READOUT]);
        assert!(secs[0].1 >= 0.004, "{secs:?}");
        assert!(record(|| ()).1.is_empty());
    }
}

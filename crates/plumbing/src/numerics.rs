//! Process-wide settings that make CPU training fast and its speed steady, applied once by the
//! binary before any worker thread exists (threads inherit both).
//!
//! * **Flush-to-zero / denormals-are-zero** (MXCSR bits 0x8040): Adam's second-moment estimates
//!   decay into the denormal range during training, and every operation on a denormal costs
//!   ~100 cycles; measured on this project's 2-core machine, a quick SGFN step climbed from 9.1 to
//!   16.7 ms without it and stayed flat with it. Values below 1.2e-38 become 0, which changes no
//!   metric a model is judged by (libtorch's `set_flush_denormal` does the same).
//! * **No per-call `mmap` for large buffers**: glibc maps every allocation over its threshold
//!   (32 MiB at most) afresh and unmaps it on free, so a training step pays the page faults of
//!   its activations every time (36 % of an SGPN step in kernel page-fault handling, measured
//!   with `perf`). `M_MMAP_MAX = 0` keeps them on the heap and a large `M_TRIM_THRESHOLD` keeps
//!   freed memory mapped for the next step. `KSGN_ALLOCATOR=glibc` ([`ALLOCATOR_ENV`]) keeps
//!   glibc's defaults instead, so the benchmark can measure what the setting buys (time and
//!   peak RSS, `ksgn bench --only resources`).

/// Heap memory glibc keeps after a free before returning it to the OS.
const TRIM_THRESHOLD_BYTES: i32 = 1 << 30;

/// The environment variable that chooses the allocator parameters: `tuned` (the default, the
/// module doc) or `glibc` (glibc's own, for measurements).
pub const ALLOCATOR_ENV: &str = "KSGN_ALLOCATOR";

/// A value of [`ALLOCATOR_ENV`] that is neither `tuned` nor `glibc`.
#[derive(Debug, thiserror::Error)]
#[error("{ALLOCATOR_ENV}={value:?}: expected \"tuned\" (the default) or \"glibc\" (glibc's own allocator parameters)")]
pub struct AllocatorEnvError {
    pub value: String,
}

/// What [`tune_process`] changed, for logs and benchmark reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ProcessTuning {
    pub flush_denormals: bool,
    pub heap_only_allocations: bool,
}

/// Sets flush-to-zero and denormals-are-zero on the calling thread (x86-64; elsewhere nothing).
/// Returns whether they are set. Not inlined: the compiler does not know that the assembly
/// changes floating-point semantics, and could otherwise move float arithmetic across it.
#[inline(never)]
pub fn flush_denormals() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        // `_mm_setcsr` is deprecated in favour of inline assembly; these two instructions are
        // what it compiles to.
        let mut csr: u32 = 0;
        // SAFETY: stmxcsr/ldmxcsr read and write the calling thread's SSE control register only.
        unsafe {
            std::arch::asm!("stmxcsr [{}]", in(reg) &mut csr, options(nostack));
            csr |= 0x8040;
            std::arch::asm!("ldmxcsr [{}]", in(reg) &csr, options(nostack, readonly));
        }
        true
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Whether flush-to-zero is set on the calling thread (not inlined, see [`flush_denormals`]).
#[inline(never)]
pub fn denormals_flushed() -> bool {
    let tiny = std::hint::black_box(f32::MIN_POSITIVE);
    std::hint::black_box(tiny * 0.5) == 0.0
}

/// What [`tune_process`] set in this process, for reports written later (`None`: not called).
pub fn process_tuning() -> Option<ProcessTuning> {
    TUNING.get().copied()
}

static TUNING: std::sync::OnceLock<ProcessTuning> = std::sync::OnceLock::new();

/// Both settings of the module doc (the allocator's unless [`ALLOCATOR_ENV`] says `glibc`); call
/// first thing in `main`. An unknown [`ALLOCATOR_ENV`] value changes nothing and is an error.
pub fn tune_process() -> Result<ProcessTuning, AllocatorEnvError> {
    let tune_allocator = match std::env::var(ALLOCATOR_ENV).ok().as_deref() {
        None | Some("tuned") => true,
        Some("glibc") => false,
        Some(other) => return Err(AllocatorEnvError { value: other.to_string() }),
    };
    #[cfg(target_env = "gnu")]
    // SAFETY: mallopt only changes glibc's allocator parameters; called before other threads.
    let heap_only_allocations = tune_allocator
        && unsafe {
            libc::mallopt(libc::M_MMAP_MAX, 0) == 1 && libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES) == 1
        };
    #[cfg(not(target_env = "gnu"))]
    let heap_only_allocations = {
        let _ = tune_allocator;
        false
    };
    let tuning = ProcessTuning { flush_denormals: flush_denormals(), heap_only_allocations };
    let _ = TUNING.set(tuning);
    Ok(tuning)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flush_denormals_flushes_on_this_thread_only() {
        let other = std::thread::spawn(denormals_flushed).join().unwrap();
        assert!(!other, "a fresh thread of the test harness already flushes denormals");
        let set = std::thread::spawn(|| {
            let before = denormals_flushed();
            let set = flush_denormals();
            // A thread spawned after the setting inherits it (how libtorch's pool gets it).
            let child = std::thread::spawn(denormals_flushed).join().unwrap();
            (before, set, denormals_flushed(), child)
        })
        .join()
        .unwrap();
        if cfg!(target_arch = "x86_64") {
            assert_eq!(set, (false, true, true, true));
        }
    }
}

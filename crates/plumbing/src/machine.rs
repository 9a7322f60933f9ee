//! Facts about the machine that benchmarks and study reports record, so a reader can tell what
//! ran where and whether other work shared the cores.

/// The CPU as `/proc/cpuinfo` describes it (`unknown` fields off Linux).
#[derive(Debug, Clone, PartialEq)]
pub struct Cpu {
    pub model: String,
    /// Clock of the first core at the time of reading (MHz; 0 when unknown).
    pub mhz: f64,
    pub avx512: bool,
    /// AMX tiles with bf16 (Sapphire Rapids and later).
    pub amx_bf16: bool,
    /// Cores this process may use.
    pub cores: usize,
}

/// Reads [`Cpu`] now.
pub fn cpu() -> Cpu {
    let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let field = |key: &str| {
        info.lines().find(|l| l.starts_with(key)).and_then(|l| l.split(':').nth(1)).map(|s| s.trim().to_string())
    };
    let flags = field("flags").unwrap_or_default();
    let has = |flag: &str| flags.split_whitespace().any(|x| x == flag);
    Cpu {
        model: field("model name").unwrap_or_else(|| "unknown CPU".into()),
        mhz: field("cpu MHz").and_then(|s| s.parse().ok()).unwrap_or(0.0),
        avx512: has("avx512f"),
        amx_bf16: has("amx_bf16"),
        cores: std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
    }
}

/// `"<cpu model>, <n> cores"`.
pub fn describe() -> String {
    let c = cpu();
    format!("{}, {} cores", c.model, c.cores)
}

/// The 1-minute load average as `/proc/loadavg` prints it (`unknown` off Linux).
pub fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().map(String::from))
        .unwrap_or_else(|| "unknown".into())
}

/// When set, a ksgn process writes its VmHWM (kB, peak resident set size of this process image)
/// to the file it names on exit: the benchmark's memory measurements of child processes.
pub const PEAK_RSS_ENV: &str = "KSGN_PEAK_RSS_FILE";

/// Writes VmHWM to the file named by [`PEAK_RSS_ENV`], if set (called at the end of `ksgn`'s
/// `main`). Best effort: a measurement, never a reason to fail the command.
pub fn report_peak_rss() {
    let Some(path) = std::env::var_os(PEAK_RSS_ENV) else { return };
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    if let Some(kb) = status.lines().find_map(|l| l.strip_prefix("VmHWM:")) {
        let _ = crate::write_atomic(std::path::Path::new(&path), kb.trim().trim_end_matches("kB").trim().as_bytes());
    }
}

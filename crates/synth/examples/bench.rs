//! Prints the `ksgn-synth` benchmark section: `cargo run --release -p ksgn-synth --example bench [timed_scans]`.
fn main() {
    let n = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(16);
    match ksgn_synth::bench::run(n, 0) {
        Ok(s) => print!("{s}"),
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}

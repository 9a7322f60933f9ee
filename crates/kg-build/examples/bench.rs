//! Prints the Markdown benchmark section of ksgn-kg-build:
//! `cargo run --release -p ksgn-kg-build --example bench [conceptnet_lines vg_images]`.
fn main() {
    let mut cfg = ksgn_kg_build::bench::BenchConfig::default();
    let args: Vec<usize> = std::env::args().skip(1).filter_map(|a| a.parse().ok()).collect();
    if let [c, v, ..] = args[..] {
        cfg.conceptnet_lines = c;
        cfg.vg_images = v;
    }
    match ksgn_kg_build::bench::run(&cfg) {
        Ok(md) => println!("{md}"),
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}

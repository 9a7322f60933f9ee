//! Prints the inference benchmark section (Markdown) of `ksgn-predict`.
//! `cargo run --release -p ksgn-predict --example bench [plot.png]`

fn main() {
    let plot = std::env::args().nth(1).unwrap_or_else(|| "results/predict_latency.png".into());
    let opts = ksgn_predict::bench::BenchOptions { plot: Some(plot.into()), ..Default::default() };
    match ksgn_predict::bench::run(&opts) {
        Ok(md) => print!("{md}"),
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(2);
        }
    }
}

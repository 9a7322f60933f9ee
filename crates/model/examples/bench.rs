//! Prints the model benchmark section (Markdown). Run in release mode:
//! `cargo run --release -p ksgn-model --example bench`.
fn main() {
    print!("{}", ksgn_model::bench::run(&ksgn_model::bench::BenchOptions::default()));
}

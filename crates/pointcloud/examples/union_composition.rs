//! What SGPN's union clouds hold for the pairs of one viewpoint predicate: how many of the Pu
//! sampled points are the subject's and the object's (the rest are other objects inside the
//! union box), and whether the sampled points still carry the subject − object offset that
//! decides the predicate (the mean x of the subject's points minus the object's).
//!
//! Prints a Markdown report (`results/union_composition.md` is this for `left`):
//!
//! ```sh
//! cargo run --release -p ksgn-pointcloud --example union_composition -- \
//!     data/synth-default/.ksgn-cache/o160r26-<key> left
//! ```

use ksgn_pointcloud::cache::PreparedDataset;
use ksgn_vocab::formats::Split;
use ksgn_vocab::Setting;

/// `| p10 | median | p90 |` cells of `v`.
fn quantiles(mut v: Vec<f64>) -> String {
    if v.is_empty() {
        return "– | – | –".into();
    }
    v.sort_by(f64::total_cmp);
    let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    format!("{:.2} | {:.2} | {:.2}", q(0.1), q(0.5), q(0.9))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let (Some(dir), Some(predicate)) = (args.get(1), args.get(2)) else {
        return Err("usage: union_composition CACHE_DIR PREDICATE (e.g. left)".into());
    };
    let data = PreparedDataset::open(std::path::Path::new(dir))?;
    let labels = Setting::O160R26.labels();
    let k = (0..labels.n_predicates())
        .find(|&k| labels.predicate_name(k) == predicate)
        .ok_or_else(|| format!("no predicate {predicate:?} in o160r26"))?;
    let (mut subject, mut object, mut starved, mut offset_with, mut offset_without) =
        (Vec::new(), Vec::new(), 0usize, Vec::new(), Vec::new());
    for s in data.load_split(Split::Train)? {
        let (c, pu, r) = (s.channels, s.points_per_union, s.n_predicates);
        for e in 0..s.edges.len() {
            let cloud = &s.union_points[e * (c + 1) * pu..(e + 1) * (c + 1) * pu];
            let mask = &cloud[c * pu..(c + 1) * pu];
            let (mut n1, mut n2, mut x1, mut x2) = (0usize, 0usize, 0f64, 0f64);
            for (j, &m) in mask.iter().enumerate() {
                if m == 1.0 {
                    n1 += 1;
                    x1 += cloud[j] as f64;
                } else if m == 2.0 {
                    n2 += 1;
                    x2 += cloud[j] as f64;
                }
            }
            let has = s.predicate_targets[e * r + k] > 0.5;
            if n1 > 0 && n2 > 0 {
                let dx = x1 / n1 as f64 - x2 / n2 as f64;
                if has {
                    offset_with.push(dx)
                } else {
                    offset_without.push(dx)
                }
            }
            if has {
                subject.push(n1 as f64 / pu as f64);
                object.push(n2 as f64 / pu as f64);
                starved += usize::from(n1 < 5 || n2 < 5);
            }
        }
    }
    println!("# Union clouds of the training pairs with `{predicate}`\n");
    println!(
        "SGPN's input for a pair: {} points drawn from the union box of subject and object (`{dir}`, \
         training split). Written by `cargo run --release -p ksgn-pointcloud --example union_composition -- \
         <cache> {predicate}`.\n",
        data.config.points_per_union
    );
    println!("| what | p10 | median | p90 |\n|---|---:|---:|---:|");
    let n = subject.len();
    println!("| subject's share of the union points | {} |", quantiles(subject));
    println!("| object's share of the union points | {} |", quantiles(object));
    println!(
        "| subject − object mean x of the sampled points (m), pairs with `{predicate}` | {} |",
        quantiles(offset_with)
    );
    println!("| the same, candidate pairs without it | {} |", quantiles(offset_without));
    println!("\nPairs with `{predicate}`: {n}; of them with fewer than 5 points of subject or object: {starved}.");
    Ok(())
}

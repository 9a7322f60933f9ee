//! The labelled-PLY reader (ascii and binary bodies): any bytes give a cloud or a `PlyError`,
//! never a panic, abort or unbounded allocation; with a vertex cap (taken from the input's last
//! byte), no accepted cloud has more vertices than the cap. Every dropped non-finite vertex is
//! recorded once, in file order, so the prep report can name each one.
#![no_main]
use ksgn_pointcloud::ply::{parse_labeled_ply, PlyReadOptions};
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let cap = data.last().map(|&b| b as usize % 32);
    for opts in [PlyReadOptions::default(), PlyReadOptions { max_vertices: cap, ..Default::default() }] {
        if let Ok(read) = parse_labeled_ply(data, Path::new("fuzz.ply"), &opts) {
            let cloud = read.cloud;
            // The reader's contract: one entry per kept vertex in every per-vertex vector.
            let n = cloud.len();
            assert_eq!(cloud.instances.len(), n);
            if let Some(c) = &cloud.colors {
                assert_eq!(c.len(), n);
            }
            assert!(cloud.positions.iter().flatten().all(|c| c.is_finite()));
            assert!(opts.max_vertices.is_none_or(|cap| n <= cap));
            assert_eq!(read.nonfinite_vertices.len(), read.nonfinite_skipped);
            assert!(read.nonfinite_vertices.windows(2).all(|w| w[0].index < w[1].index));
        }
    }
});

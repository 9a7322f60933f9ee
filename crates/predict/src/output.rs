//! Every output file of one prediction, each written atomically into the output directory.

use crate::error::Result;
use crate::graph::SceneGraph;
use crate::ply_io::write_colored_ply;
use crate::render::{write_dot_and_svg, DotBinary, SvgRenderer};
use ksgn_plumbing::write_atomic;
use ksgn_pointcloud::PointCloud;
use std::path::{Path, PathBuf};

/// File names inside the output directory.
pub const JSON_FILE: &str = "scene_graph.json";
pub const TRIPLETS_FILE: &str = "triplets.txt";
pub const GRAPH_STEM: &str = "scene_graph";
pub const COLORED_PLY_FILE: &str = "scan_by_class.ply";

/// What [`write_outputs`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct OutputFiles {
    pub json: PathBuf,
    pub triplets: PathBuf,
    pub dot: PathBuf,
    pub svg: PathBuf,
    pub svg_renderer: SvgRenderer,
    pub colored_ply: PathBuf,
}

/// Writes the JSON graph, the triplet list, DOT, SVG and the class-coloured PLY of `scan`.
pub fn write_outputs(
    graph: &SceneGraph,
    scan: &PointCloud,
    out_dir: &Path,
    dot_binary: DotBinary,
) -> Result<OutputFiles> {
    let json = out_dir.join(JSON_FILE);
    write_atomic(&json, graph.to_json_pretty().as_bytes())?;
    let triplets = out_dir.join(TRIPLETS_FILE);
    write_atomic(&triplets, graph.triplet_lines().as_bytes())?;
    let svg_renderer = write_dot_and_svg(graph, out_dir, GRAPH_STEM, dot_binary)?;
    let class_of: std::collections::HashMap<u32, usize> = graph.objects.iter().map(|o| (o.id, o.class_index)).collect();
    let colored_ply = out_dir.join(COLORED_PLY_FILE);
    write_colored_ply(&colored_ply, scan, &class_of)?;
    Ok(OutputFiles {
        json,
        triplets,
        dot: out_dir.join(format!("{GRAPH_STEM}.dot")),
        svg: out_dir.join(format!("{GRAPH_STEM}.svg")),
        svg_renderer,
        colored_ply,
    })
}

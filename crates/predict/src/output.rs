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
/// The coloured PLY's legend: which colour is which class.
pub const COLORED_PLY_LEGEND_FILE: &str = "scan_by_class.legend.csv";

/// What [`write_outputs`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct OutputFiles {
    pub json: PathBuf,
    pub triplets: PathBuf,
    pub dot: PathBuf,
    pub svg: PathBuf,
    pub svg_renderer: SvgRenderer,
    /// The built-in picture as PNG (the same layout as the built-in SVG).
    pub png: PathBuf,
    pub colored_ply: PathBuf,
    pub colored_ply_legend: PathBuf,
}

impl OutputFiles {
    /// `wrote:` and every file, one a line.
    pub fn describe(&self) -> String {
        let svg = format!("{} ({:?} renderer)", self.svg.display(), self.svg_renderer);
        let mut s = String::from("wrote:");
        for f in [
            self.json.display().to_string(),
            self.triplets.display().to_string(),
            self.dot.display().to_string(),
            svg,
            self.png.display().to_string(),
            self.colored_ply.display().to_string(),
            format!("{} (the PLY's colours)", self.colored_ply_legend.display()),
        ] {
            s.push_str("\n  ");
            s.push_str(&f);
        }
        s
    }
}

/// Writes the JSON graph, the triplet list, DOT, SVG, PNG and the class-coloured PLY of `scan`.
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
    let png = out_dir.join(format!("{GRAPH_STEM}.png"));
    crate::render::write_png(graph, &png)?;
    let color_of: std::collections::HashMap<u32, [u8; 3]> =
        graph.objects.iter().map(|o| (o.id, crate::ply_io::class_color(o.class_index, &o.class))).collect();
    let colored_ply = out_dir.join(COLORED_PLY_FILE);
    write_colored_ply(&colored_ply, scan, &color_of)?;
    let colored_ply_legend = out_dir.join(COLORED_PLY_LEGEND_FILE);
    write_atomic(&colored_ply_legend, ply_legend(graph).as_bytes())?;
    Ok(OutputFiles {
        json,
        triplets,
        dot: out_dir.join(format!("{GRAPH_STEM}.dot")),
        svg: out_dir.join(format!("{GRAPH_STEM}.svg")),
        svg_renderer,
        png,
        colored_ply,
        colored_ply_legend,
    })
}

/// `class,colour,r,g,b,objects`: every predicted class of the graph (most objects first), then
/// the grey of points whose object has no prediction.
fn ply_legend(graph: &SceneGraph) -> String {
    let mut classes: std::collections::BTreeMap<(usize, &str), usize> = std::collections::BTreeMap::new();
    for o in &graph.objects {
        *classes.entry((o.class_index, o.class.as_str())).or_default() += 1;
    }
    let mut rows: Vec<_> = classes.into_iter().collect();
    rows.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    let line = |name: &str, [r, g, b]: [u8; 3], n: usize| format!("{name},#{r:02x}{g:02x}{b:02x},{r},{g},{b},{n}\n");
    let mut s = String::from("class,colour,r,g,b,objects\n");
    for ((index, name), n) in rows {
        // Class names hold no commas or quotes (the 3DSSG vocabularies).
        s.push_str(&line(name, crate::ply_io::class_color(index, name), n));
    }
    s.push_str(&line("(no prediction)", crate::ply_io::UNPREDICTED_COLOR, 0));
    s
}

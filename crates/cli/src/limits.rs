//! `--max-vertices`, `--max-objects`, `--max-edges`: the resource caps of `ksgn prep` and
//! `ksgn predict` (see `ksgn_pointcloud::config::ResourceLimits`).

use ksgn_pointcloud::config::ResourceLimits;

#[derive(clap::Args, Debug, Clone)]
pub struct LimitArgs {
    /// Refuse a scan PLY with more vertices (bounds the memory of reading it).
    #[arg(long, default_value_t = ResourceLimits::default().max_vertices)]
    pub max_vertices: usize,
    /// Refuse a scan with more objects.
    #[arg(long, default_value_t = ResourceLimits::default().max_objects)]
    pub max_objects: usize,
    /// Refuse a scan with more directed candidate edges (bounds the union clouds and the model's
    /// memory).
    #[arg(long, default_value_t = ResourceLimits::default().max_edges)]
    pub max_edges: usize,
}

impl LimitArgs {
    pub fn limits(&self) -> ResourceLimits {
        ResourceLimits { max_vertices: self.max_vertices, max_objects: self.max_objects, max_edges: self.max_edges }
    }
}

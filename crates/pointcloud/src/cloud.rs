//! [`PointCloud`]: the workspace's one in-memory point cloud. The PLY reader fills it, the
//! sample builder ([`crate::prep::SampleBuilder`]) and its parts read it, prediction reads scans
//! and frames into it and writes the class-coloured PLY from it.

/// A segmented point cloud: V points, each with an instance id (0 = unlabelled, never a node)
/// and whatever per-point labels its source had. Every vector has one entry per point.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PointCloud {
    /// `[V]` xyz (metres for 3RScan).
    pub positions: Vec<[f32; 3]>,
    /// `[V]` rgb, if known.
    pub colors: Option<Vec<[u8; 3]>>,
    /// `[V]` instance ids.
    pub instances: Vec<u32>,
    /// `[V]` 3RScan global class ids (`globalId`), if known.
    pub global_id: Option<Vec<u32>>,
    /// `[V]` NYU40 class ids, if known.
    pub nyu40: Option<Vec<u8>>,
    /// `[V]` Eigen13 class ids, if known.
    pub eigen13: Option<Vec<u8>>,
    /// `[V]` RIO27 class ids, if known.
    pub rio27: Option<Vec<u8>>,
}

impl PointCloud {
    /// A cloud of positions, optional colours and instance ids, without class labels.
    pub fn new(positions: Vec<[f32; 3]>, colors: Option<Vec<[u8; 3]>>, instances: Vec<u32>) -> PointCloud {
        PointCloud { positions, colors, instances, ..Default::default() }
    }

    pub fn len(&self) -> usize {
        self.positions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Checks that every per-point vector has one entry per position.
    pub fn check_lengths(&self) -> Result<(), String> {
        let n = self.positions.len();
        let mut lengths = vec![("instance ids", self.instances.len())];
        lengths.extend(self.colors.as_ref().map(|c| ("colours", c.len())));
        lengths.extend(self.global_id.as_ref().map(|c| ("global ids", c.len())));
        for (what, labels) in
            [("NYU40 labels", &self.nyu40), ("Eigen13 labels", &self.eigen13), ("RIO27 labels", &self.rio27)]
        {
            lengths.extend(labels.as_ref().map(|c| (what, c.len())));
        }
        match lengths.into_iter().find(|&(_, len)| len != n) {
            Some((what, len)) => Err(format!("{len} {what} for {n} points")),
            None => Ok(()),
        }
    }

    /// The points `keep` (indices, in the order given), with every per-point vector.
    pub fn subset(&self, keep: &[usize]) -> PointCloud {
        fn pick<T: Copy>(v: &[T], keep: &[usize]) -> Vec<T> {
            keep.iter().map(|&i| v[i]).collect()
        }
        PointCloud {
            positions: pick(&self.positions, keep),
            colors: self.colors.as_deref().map(|c| pick(c, keep)),
            instances: pick(&self.instances, keep),
            global_id: self.global_id.as_deref().map(|c| pick(c, keep)),
            nyu40: self.nyu40.as_deref().map(|c| pick(c, keep)),
            eigen13: self.eigen13.as_deref().map(|c| pick(c, keep)),
            rio27: self.rio27.as_deref().map(|c| pick(c, keep)),
        }
    }
}

//! `labels.instances.annotated.v2.ply`: the labelled 3RScan vertex cloud
//! (docs/reference-implementations.md §1.1).
//!
//! Vertex properties `x y z` (float), `red green blue` (uchar), `objectId` `globalId` (ushort),
//! `NYU40` `Eigen13` `RIO27` (uchar); faces `list uchar int vertex_indices` may follow.

use std::io::{self, Write};

mod read;
pub use read::{
    parse_labeled_ply, read_labeled_ply, LabeledPly, NonFiniteVertex, PlyError, PlyPosition, PlyReadOptions, ScalarType,
};

/// Encoding of a PLY body.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlyFormat {
    Ascii,
    BinaryLittleEndian,
    BinaryBigEndian,
}

impl PlyFormat {
    pub fn header_name(self) -> &'static str {
        match self {
            PlyFormat::Ascii => "ascii",
            PlyFormat::BinaryLittleEndian => "binary_little_endian",
            PlyFormat::BinaryBigEndian => "binary_big_endian",
        }
    }
}

/// One vertex of a 3RScan labelled PLY.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LabeledVertex {
    pub position: [f32; 3],
    pub color: [u8; 3],
    /// Instance id (`objectId`), 0 = unlabelled.
    pub object_id: u16,
    /// 3RScan global class id (`globalId`).
    pub global_id: u16,
    pub nyu40: u8,
    pub eigen13: u8,
    pub rio27: u8,
}

/// Writes vertices in the 3RScan v2 property order (no faces).
pub fn write_labeled_ply<W: Write>(mut w: W, vertices: &[LabeledVertex], format: PlyFormat) -> io::Result<()> {
    write!(
        w,
        "ply\nformat {} 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
         property uchar red\nproperty uchar green\nproperty uchar blue\nproperty ushort objectId\n\
         property ushort globalId\nproperty uchar NYU40\nproperty uchar Eigen13\nproperty uchar RIO27\n\
         element face 0\nproperty list uchar int vertex_indices\nend_header\n",
        format.header_name(),
        vertices.len()
    )?;
    match format {
        PlyFormat::Ascii => {
            for v in vertices {
                let [x, y, z] = v.position;
                let [r, g, b] = v.color;
                writeln!(
                    w,
                    "{x} {y} {z} {r} {g} {b} {} {} {} {} {}",
                    v.object_id, v.global_id, v.nyu40, v.eigen13, v.rio27
                )?;
            }
        }
        PlyFormat::BinaryLittleEndian | PlyFormat::BinaryBigEndian => {
            let le = format == PlyFormat::BinaryLittleEndian;
            let mut buf = Vec::with_capacity(vertices.len() * 22);
            for v in vertices {
                for c in v.position {
                    buf.extend_from_slice(&if le { c.to_le_bytes() } else { c.to_be_bytes() });
                }
                buf.extend_from_slice(&v.color);
                for id in [v.object_id, v.global_id] {
                    buf.extend_from_slice(&if le { id.to_le_bytes() } else { id.to_be_bytes() });
                }
                buf.extend_from_slice(&[v.nyu40, v.eigen13, v.rio27]);
            }
            w.write_all(&buf)?;
        }
    }
    w.flush()
}

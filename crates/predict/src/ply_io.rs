//! The writer of the class-coloured PLY (ascii `x y z red green blue`) and its palette. Scans
//! are read by the workspace's one PLY reader, `ksgn_pointcloud::ply`.

use crate::error::Result;
use ksgn_plumbing::write_atomic;
use ksgn_pointcloud::PointCloud;
use std::path::Path;

/// Colour of class index `c`: a fixed palette (golden-ratio hue steps, two saturation/value
/// levels), distinct for every class of the 160-class setting. Unpredicted points are grey.
pub fn class_color(c: usize) -> [u8; 3] {
    let h = (c as f64 * 0.618_033_988_749_895).fract();
    let (s, v) = if (c / 40).is_multiple_of(2) { (0.75, 0.95) } else { (0.55, 0.7) };
    hsv_to_rgb(h, s - 0.1 * ((c / 80) as f64), v)
}

/// Colour of points that belong to no predicted object.
pub const UNPREDICTED_COLOR: [u8; 3] = [128, 128, 128];

fn hsv_to_rgb(h: f64, s: f64, v: f64) -> [u8; 3] {
    let i = (h * 6.0).floor();
    let f = h * 6.0 - i;
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - f * s), v * (1.0 - (1.0 - f) * s));
    let (r, g, b) = match i as i32 % 6 {
        0 => (v, t, p),
        1 => (q, v, p),
        2 => (p, v, t),
        3 => (p, q, v),
        4 => (t, p, v),
        _ => (v, p, q),
    };
    [r, g, b].map(|x| (x * 255.0).round() as u8)
}

/// The class-coloured PLY as ascii text: `x y z red green blue` per point.
pub fn colored_ply_text(positions: &[[f32; 3]], colors: &[[u8; 3]]) -> String {
    let mut s = format!(
        "ply\nformat ascii 1.0\ncomment ksgn predict: points coloured by predicted class\nelement vertex {}\n\
         property float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\n\
         property uchar blue\nend_header\n",
        positions.len()
    );
    for (p, c) in positions.iter().zip(colors) {
        s.push_str(&format!("{} {} {} {} {} {}\n", p[0], p[1], p[2], c[0], c[1], c[2]));
    }
    s
}

/// Writes the cloud coloured by `class_of_instance` (instance id → predicted class index); its
/// own colours are not used.
pub fn write_colored_ply(
    path: &Path,
    cloud: &PointCloud,
    class_of_instance: &std::collections::HashMap<u32, usize>,
) -> Result<()> {
    let colors: Vec<[u8; 3]> = cloud
        .instances
        .iter()
        .map(|i| class_of_instance.get(i).map_or(UNPREDICTED_COLOR, |&c| class_color(c)))
        .collect();
    Ok(write_atomic(path, colored_ply_text(&cloud.positions, &colors).as_bytes())?)
}

/// The points of a class-coloured PLY as [`colored_ply_text`] writes it: checks its header
/// line by line (so the file is what that writer makes) and returns each vertex's position and
/// colour. For tests: our output is the only PLY read this way.
#[cfg(test)]
pub(crate) fn colored_ply_points(text: &str) -> Vec<([f32; 3], [u8; 3])> {
    let header_end = text.find("end_header\n").expect("end_header") + "end_header\n".len();
    let n: usize = text.lines().find_map(|l| l.strip_prefix("element vertex ")).expect("vertex count").parse().unwrap();
    let header = colored_ply_text(&[], &[]).replace("element vertex 0\n", &format!("element vertex {n}\n"));
    assert_eq!(&text[..header_end], header);
    let points: Vec<([f32; 3], [u8; 3])> = text[header_end..]
        .lines()
        .map(|l| {
            let f: Vec<&str> = l.split(' ').collect();
            assert_eq!(f.len(), 6, "{l}");
            let p = |i: usize| f[i].parse::<f32>().unwrap();
            let c = |i: usize| f[i].parse::<u8>().unwrap();
            ([p(0), p(1), p(2)], [c(3), c(4), c(5)])
        })
        .collect();
    assert_eq!(points.len(), n);
    points
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colored_ply_round_trips_and_palette_is_distinct() {
        let pos = vec![[0.5f32, -1.25, 2.0], [3.0, 4.0, 5.0]];
        let col = vec![class_color(0), class_color(159)];
        let text = colored_ply_text(&pos, &col);
        let back = colored_ply_points(&text);
        assert_eq!(back, pos.into_iter().zip(col).collect::<Vec<_>>());
        let palette: std::collections::HashSet<[u8; 3]> = (0..160).map(class_color).collect();
        assert_eq!(palette.len(), 160);
        assert!(!palette.contains(&UNPREDICTED_COLOR));
    }
}

//! The writer of the class-coloured PLY (ascii `x y z red green blue`) and its palette. Scans
//! are read by the workspace's one PLY reader, `ksgn_pointcloud::ply`.

use crate::error::Result;
use ksgn_plumbing::write_atomic;
use ksgn_pointcloud::PointCloud;
use std::path::Path;

/// The room surfaces' fixed colours: most of a scan's points, bordering each other, so far apart
/// from each other (dark floor, pale wall, sky-blue ceiling) and from the palette's hues.
pub const STRUCTURE_COLORS: [(&str, [u8; 3]); 3] =
    [("floor", [101, 67, 33]), ("wall", [230, 226, 214]), ("ceiling", [143, 188, 235])];

/// Colour of class `name` (index `c` of its setting): the room surfaces' [`STRUCTURE_COLORS`],
/// every other class a fixed palette entry (golden-ratio hue steps, two saturation/value levels),
/// distinct for every class of the 160-class setting. Unpredicted points are grey.
pub fn class_color(c: usize, name: &str) -> [u8; 3] {
    if let Some((_, color)) = STRUCTURE_COLORS.iter().find(|(n, _)| *n == name) {
        return *color;
    }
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

/// Writes the cloud coloured by `color_of_instance` (instance id → its predicted class's
/// [`class_color`]); its own colours are not used.
pub fn write_colored_ply(
    path: &Path,
    cloud: &PointCloud,
    color_of_instance: &std::collections::HashMap<u32, [u8; 3]>,
) -> Result<()> {
    let colors: Vec<[u8; 3]> =
        cloud.instances.iter().map(|i| color_of_instance.get(i).copied().unwrap_or(UNPREDICTED_COLOR)).collect();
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
        let col = vec![class_color(0, "chair"), class_color(159, "table")];
        let text = colored_ply_text(&pos, &col);
        let back = colored_ply_points(&text);
        assert_eq!(back, pos.into_iter().zip(col).collect::<Vec<_>>());
        let labels = ksgn_vocab::Setting::O160R26.labels();
        let palette: Vec<[u8; 3]> = (0..labels.n_classes()).map(|c| class_color(c, &labels.classes[c])).collect();
        let distinct: std::collections::HashSet<[u8; 3]> = palette.iter().copied().collect();
        assert_eq!(distinct.len(), labels.n_classes());
        assert!(!distinct.contains(&UNPREDICTED_COLOR));
    }

    /// Floor, wall and ceiling are far apart from each other and from every other class's colour
    /// (Euclidean RGB distance), in both settings.
    #[test]
    fn room_surfaces_are_far_apart_in_colour() {
        let dist =
            |a: [u8; 3], b: [u8; 3]| a.iter().zip(b).map(|(&x, y)| (x as f64 - y as f64).powi(2)).sum::<f64>().sqrt();
        for (i, (a, ca)) in STRUCTURE_COLORS.iter().enumerate() {
            for (b, cb) in &STRUCTURE_COLORS[i + 1..] {
                assert!(dist(*ca, *cb) > 90.0, "{a} and {b}: {}", dist(*ca, *cb));
            }
        }
        for setting in ksgn_vocab::Setting::ALL {
            let labels = setting.labels();
            for c in 0..labels.n_classes() {
                let name = labels.classes[c].as_str();
                let color = class_color(c, name);
                for (s, cs) in STRUCTURE_COLORS.iter().filter(|(s, _)| *s != name) {
                    assert!(dist(color, *cs) > 50.0, "{setting} {name} is close to {s}: {}", dist(color, *cs));
                }
            }
        }
    }
}

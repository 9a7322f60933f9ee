//! Figures of `ksgn-kg-build`: ConceptNet-format parse throughput against `zcat` of the same
//! file, peak memory of the streaming VG parser on a realistic-format file, and the time of the
//! default `build_external`. Files are generated deterministically from a seed into a temp dir.

use anyhow::Context;
use ksgn_kg_build::{build_external, conceptnet, vg, KgSources};
use ksgn_plumbing::{machine, IoError};
use std::fmt::Write as _;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::time::Instant;

/// Sizes of the generated inputs.
#[derive(Debug, Clone, Copy)]
pub struct BenchConfig {
    /// ConceptNet assertion lines (≈ 300 bytes each uncompressed).
    pub conceptnet_lines: usize,
    /// VG images (≈ 20 relationships each, ≈ 9 kB per image).
    pub vg_images: usize,
    pub seed: u64,
}

impl Default for BenchConfig {
    fn default() -> Self {
        // ≈ 300 MB ConceptNet text (≈ 1/25 of the real dump), ≈ 250 MB VG (≈ 1/3 of v1.4).
        Self { conceptnet_lines: 1_000_000, vg_images: 30_000, seed: 7 }
    }
}

/// A small deterministic generator (SplitMix64) so the crate needs no rand dependency.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn pick<'a>(&mut self, v: &[&'a str]) -> &'a str {
        v[(self.next() % v.len() as u64) as usize]
    }
}

const WORDS: [&str; 24] = [
    "chair",
    "table",
    "lamp",
    "pillow",
    "bed",
    "window",
    "door",
    "cabinet",
    "shelf",
    "sofa",
    "book",
    "cup",
    "context",
    "matter_lot",
    "example",
    "behaviour",
    "kitchen",
    "floor",
    "wall",
    "towel",
    "sink",
    "mirror",
    "plant",
    "box",
];
const RELS: [&str; 6] = ["RelatedTo", "IsA", "PartOf", "UsedFor", "CapableOf", "AtLocation"];

/// Writes `lines` ConceptNet 5.7 assertion lines (the real column layout and JSON key order).
pub fn write_conceptnet(path: &Path, lines: usize, seed: u64) -> Result<u64, IoError> {
    let f = std::fs::File::create(path).map_err(IoError::at(path))?;
    let mut gz = flate2::write::GzEncoder::new(BufWriter::with_capacity(1 << 20, f), flate2::Compression::new(6));
    let mut rng = Rng(seed);
    let mut raw = 0u64;
    for _ in 0..lines {
        let (r, a, b) = (rng.pick(&RELS), rng.pick(&WORDS), rng.pick(&WORDS));
        let w = (rng.next() % 4000) as f64 / 1000.0 + 0.1;
        let line = format!(
            "/a/[/r/{r}/,/c/en/{a}/n/,/c/en/{b}/]\t/r/{r}\t/c/en/{a}/n\t/c/en/{b}\t{{\"dataset\": \"/d/conceptnet/4/en\", \"license\": \"cc:by/4.0\", \"sources\": [{{\"activity\": \"/s/activity/omcs/omcs1_possibly_free_text\", \"contributor\": \"/s/contributor/omcs/user{}\"}}], \"surfaceEnd\": \"{b}\", \"surfaceStart\": \"{a}\", \"surfaceText\": \"[[{a}]] is related to [[{b}]]\", \"weight\": {w:.3}}}\n",
            rng.next() % 10000
        );
        raw += line.len() as u64;
        gz.write_all(line.as_bytes()).map_err(IoError::at(path))?;
    }
    gz.finish().and_then(|mut w| w.flush()).map_err(IoError::at(path))?;
    Ok(raw)
}

/// Writes a VG v1.4-format `relationships.json` with `images` images.
pub fn write_vg(path: &Path, images: usize, seed: u64) -> Result<u64, IoError> {
    let f = std::fs::File::create(path).map_err(IoError::at(path))?;
    let mut w = BufWriter::with_capacity(1 << 20, f);
    let mut rng = Rng(seed);
    let preds = ["ON", "has", "wearing", "near", "in front of", "behind", "under", "sitting on"];
    let mut out = String::from("[");
    let mut bytes = 0u64;
    let mut id = 1u64;
    for i in 0..images {
        out.push_str(if i == 0 { "{\"relationships\": [" } else { ", {\"relationships\": [" });
        for k in 0..20 {
            let (s, o, p) = (rng.pick(&WORDS), rng.pick(&WORDS), rng.pick(&preds));
            let merged = if rng.next().is_multiple_of(3) {
                format!("\"merged_object_ids\": [{}], ", id + 7)
            } else {
                String::new()
            };
            let _ = write!(
                out,
                "{}{{\"predicate\": \"{p}\", \"object\": {{\"h\": {}, \"object_id\": {}, {merged}\"synsets\": [\"{o}.n.01\"], \"w\": 722, \"y\": 308, \"x\": 78, \"names\": [\"{o}\"]}}, \"relationship_id\": {}, \"synsets\": [\"along.r.01\"], \"subject\": {{\"name\": \"{s}\", \"h\": 192, \"synsets\": [\"{s}.n.01\"], \"object_id\": {}, \"w\": 274, \"y\": 338, \"x\": 119}}}}",
                if k == 0 { "" } else { ", " },
                rng.next() % 500,
                id,
                id + 1,
                id + 2
            );
            id += 3;
        }
        let _ = write!(out, "], \"image_id\": {}}}", i + 1);
        if out.len() > 1 << 20 {
            bytes += out.len() as u64;
            w.write_all(out.as_bytes()).map_err(IoError::at(path))?;
            out.clear();
        }
    }
    out.push(']');
    bytes += out.len() as u64;
    w.write_all(out.as_bytes()).and_then(|_| w.flush()).map_err(IoError::at(path))?;
    Ok(bytes)
}

/// `VmHWM` (peak resident set) of this process in kB, if /proc is available.
pub fn vm_hwm_kb() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    s.lines().find(|l| l.starts_with("VmHWM:"))?.split_whitespace().nth(1)?.parse().ok()
}

/// Resets the peak-RSS counter (`/proc/self/clear_refs` = 5), so VmHWM measures what follows.
fn reset_hwm() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// Runs all measurements and returns the Markdown section.
pub fn run(cfg: &BenchConfig) -> anyhow::Result<String> {
    let dir = tempfile::tempdir().context("creating a temporary folder")?;
    let cn = dir.path().join("conceptnet-assertions-bench.csv.gz");
    let raw = write_conceptnet(&cn, cfg.conceptnet_lines, cfg.seed)?;
    let gz_bytes = std::fs::metadata(&cn).map_err(IoError::at(&cn))?.len();
    // Baseline: zcat of the same file (the decompression bound), output discarded.
    let t = Instant::now();
    let zcat = std::process::Command::new("sh").arg("-c").arg(format!("zcat '{}' > /dev/null", cn.display())).status();
    let zcat_s = t.elapsed().as_secs_f64();
    let zcat_ok = matches!(zcat, Ok(s) if s.success());
    let t = Instant::now();
    let mut related = 0usize;
    let stats = conceptnet::for_each_assertion(&cn, |a| related += (a.rel == "/r/RelatedTo") as usize)?;
    let parse_s = t.elapsed().as_secs_f64();
    drop(std::fs::remove_file(&cn));

    let vgp = dir.path().join("relationships-bench.json");
    let vg_bytes = write_vg(&vgp, cfg.vg_images, cfg.seed)?;
    let reset = reset_hwm();
    let hwm_before = vm_hwm_kb();
    let t = Instant::now();
    let mut rels = 0usize;
    let images = vg::for_each_relationship_image(&vgp, |_, img| rels += img.relationships.len())?;
    let vg_s = t.elapsed().as_secs_f64();
    let hwm_after = vm_hwm_kb();

    let t = Instant::now();
    let built = build_external(ksgn_vocab::Setting::O160R26, &KgSources::default());
    let build_s = t.elapsed().as_secs_f64();

    let mb = |b: u64| b as f64 / 1e6;
    let cpu = machine::cpu();
    let mut md = String::new();
    let _ = writeln!(md, "## Knowledge-graph builder (`ksgn-kg-build`)\n");
    let _ = writeln!(
        md,
        "Machine: `{}`, nproc {}; 1 thread (the parsers are sequential streams); seed {}.\n",
        cpu.model, cpu.cores, cfg.seed
    );
    let _ = writeln!(md, "| measurement | input | time (s) | throughput | ratio |\n|---|---|---|---|---|");
    if zcat_ok {
        let _ = writeln!(md, "| `zcat` (baseline, decompression only) | {} lines, {:.0} MB text / {:.0} MB gz | {zcat_s:.2} | {:.0} MB/s | 1.00 |", cfg.conceptnet_lines, mb(raw), mb(gz_bytes), mb(raw) / zcat_s);
    }
    let _ = writeln!(
        md,
        "| ConceptNet parse (gunzip + 5-column split, {} RelatedTo) | same file | {parse_s:.2} | {:.0} MB/s | {} |",
        related,
        mb(stats.bytes) / parse_s,
        if zcat_ok { format!("{:.2}× zcat time", parse_s / zcat_s) } else { "zcat unavailable".into() }
    );
    let _ = writeln!(md, "| VG relationships.json stream | {images} images, {rels} relationships, {:.0} MB | {vg_s:.2} | {:.0} MB/s | – |", mb(vg_bytes), mb(vg_bytes) / vg_s);
    match &built {
        Ok((kg, m, _)) => {
            let src: Vec<String> = m.sources.iter().map(|s| format!("{} ({})", s.source, s.kind)).collect();
            let _ = writeln!(md, "| default `build_external` O160R26 | {} | {build_s:.2} | – | – |", src.join(", "));
            let _ = kg;
        }
        Err(e) => {
            let _ = writeln!(md, "| default `build_external` O160R26 | failed: {e} | – | – | – |");
        }
    }
    let _ = writeln!(
        md,
        "\nPeak resident memory (VmHWM) of the VG parse on the {:.0} MB file: {} kB after (reset before: {}; {} kB at start) — the whole file is never held in memory.",
        mb(vg_bytes),
        hwm_after.map_or("n/a".into(), |v| v.to_string()),
        if reset { "yes" } else { "no, so this is the process peak" },
        hwm_before.map_or("n/a".into(), |v| v.to_string())
    );
    Ok(md)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_generated_files_parse_cleanly_with_the_streaming_parsers() {
        let dir = tempfile::tempdir().unwrap();
        let cn = dir.path().join("assertions.csv.gz");
        let raw = write_conceptnet(&cn, 50, 3).unwrap();
        let mut related = 0;
        let stats = conceptnet::for_each_assertion(&cn, |a| related += (a.rel == "/r/RelatedTo") as usize).unwrap();
        assert_eq!((stats.lines, stats.assertions, stats.dirty, stats.bytes), (50, 50, 0, raw));
        assert!(related > 0);
        let vgp = dir.path().join("relationships.json");
        let bytes = write_vg(&vgp, 3, 3).unwrap();
        assert_eq!(bytes, std::fs::metadata(&vgp).unwrap().len());
        let mut rels = 0;
        let images = vg::for_each_relationship_image(&vgp, |_, img| rels += img.relationships.len()).unwrap();
        assert_eq!((images, rels), (3, 60));
    }
}

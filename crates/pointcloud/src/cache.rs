//! The preprocessed cache: `prepare` a dataset root once, reuse it while nothing changes.
//!
//! Layout: `<cache_root>/<setting>-<key16>/` with `train.samples`, `validation.samples`,
//! `test.samples` and `manifest.json` (key, config, summary). The key is the SHA-256 of the cache
//! format version, [`PrepConfig::hash`] and the dataset's files (name and content hash of every
//! annotation file and every scan's PLY and semseg; [`ContentHashes`] remembers the hashes in
//! `<cache_root>/fingerprints.tsv` by path, size and modification time, so only new or changed
//! files are read). Writing is atomic: everything goes to a temporary
//! sibling folder, `manifest.json` last (the completion marker), then the folder is renamed.
//!
//! `.samples` format (all little endian): magic `KSGNSMP1`, u32 version, u64 sample count, then per
//! sample: `scan_id` (u64 byte length + UTF-8), u64 `channels`, `points_per_object`,
//! `points_per_union`, `n_predicates`, then the arrays of [`SceneSample`] in declaration order,
//! each as u64 element count + raw elements: object_ids u32, object_points f32, object_context f32,
//! edges u32 (2 per edge), union_points f32, union_context f32, edge_descriptor f32,
//! object_labels i64, predicate_targets f32, gt_triplets u32 (3 per triplet).

use crate::config::PrepConfig;
use crate::drops::{
    DropAction, DropPolicy, DroppedRecord, LeftOutRecord, LossyScan, PrepReport, RecordPosition, REPORT_FILE,
};
use crate::prep::{sample_scan_with_drops, ScanSkips};
use crate::readers::{
    check_listed_once, read_relationships, read_scenes, read_split_file, splits_from_scenes, ListedScan,
};
use crate::PrepError;
use indicatif::{ProgressBar, ProgressStyle};
use ksgn_vocab::formats::{ScanRelationships, Split, PLY_FILE, RELATIONSHIPS_FILE, SCENES_FILE, SEMSEG_FILE};
use ksgn_vocab::{SceneSample, Setting};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::collections::{BTreeMap, HashMap};
use std::fmt;
use std::path::{Path, PathBuf};

const MAGIC: &[u8; 8] = b"KSGNSMP1";
/// 2: objects and edges sampled from per-id generators (`crate::parts`).
const FORMAT_VERSION: u32 = 2;
const MANIFEST: &str = "manifest.json";
/// 3DSSG_subset files used when the full `relationships.json` is absent (sub-graphs merged per scan).
pub(crate) const SUBSET_FILES: [&str; 2] = ["relationships_train.json", "relationships_validation.json"];
const MAX_EXAMPLES: usize = 20;
/// Dropped records listed in the summary; the report file has them all.
const MAX_DROPPED_LISTED: usize = 5;

/// Figures of one split.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SplitSummary {
    pub scans_listed: usize,
    pub scans_used: usize,
    pub objects: usize,
    pub edges: usize,
    /// Candidate edges with at least one ground-truth predicate.
    pub positive_edges: usize,
    pub gt_triplets: usize,
    /// Sampled object points (N·P) of the split.
    pub object_points: usize,
}

/// Closing summary of a preprocessing run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PrepSummary {
    pub setting: Option<Setting>,
    pub splits: BTreeMap<String, SplitSummary>,
    /// Scans not used, by reason (missing folder / PLY / semseg, unreadable file, < 2 objects).
    pub scans_skipped: BTreeMap<String, usize>,
    /// The first few skip messages (file and position of the error).
    pub skip_examples: Vec<String>,
    /// Counted object / vertex / relationship skips over all used scans.
    pub skips: ScanSkips,
    pub seconds: f64,
    /// True when `prepare` returned an existing cache.
    #[serde(default)]
    pub from_cache: bool,
    /// Split name → the file that lists its scans (a split file, possibly absent, or
    /// `3RScan.json`): named when a command needs a split that turned out empty.
    #[serde(default)]
    pub split_files: BTreeMap<String, PathBuf>,
    /// Input records dropped as defects ([`crate::drops`]), over all scans.
    #[serde(default)]
    pub dropped: usize,
    /// The first few of them (all are in [`PrepSummary::report`]).
    #[serde(default)]
    pub first_dropped: Vec<DroppedRecord>,
    /// Scans that lost more than half of their relationships, and the first of them.
    #[serde(default)]
    pub lossy_scans: usize,
    #[serde(default)]
    pub first_lossy: Option<LossyScan>,
    /// `prep-report.json` of the cache (every dropped record); set when the cache is opened, as
    /// the folder may have moved.
    #[serde(skip)]
    pub report: Option<PathBuf>,
}

impl PrepSummary {
    /// Refuses the prepared data under `policy`: a strict run and any dropped record, or a scan
    /// that lost more than half of its relationships without `allow_lossy`.
    pub fn check(&self, policy: DropPolicy) -> Result<(), PrepError> {
        if policy.strict {
            if let Some(first) = self.first_dropped.first() {
                return Err(PrepError::Dropped { count: self.dropped, first: Box::new(first.clone()) });
            }
        }
        match &self.first_lossy {
            Some(scan) if !policy.allow_lossy => {
                Err(PrepError::LossyScan { scan: Box::new(scan.clone()), n_lossy: self.lossy_scans })
            }
            _ => Ok(()),
        }
    }
}

impl fmt::Display for PrepSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let setting = self.setting.map(|s| s.name()).unwrap_or("?");
        writeln!(
            f,
            "prep {setting}: {}{:.1} s",
            if self.from_cache { "reused cache, built in " } else { "" },
            self.seconds
        )?;
        writeln!(f, "  split       listed  used  objects   edges  positive  triplets")?;
        for (name, s) in &self.splits {
            writeln!(
                f,
                "  {name:<10} {:>7} {:>5} {:>8} {:>7} {:>9} {:>9}",
                s.scans_listed, s.scans_used, s.objects, s.edges, s.positive_edges, s.gt_triplets
            )?;
        }
        if !self.scans_skipped.is_empty() {
            writeln!(f, "scans skipped:")?;
            for (why, n) in &self.scans_skipped {
                writeln!(f, "  {why}: {n}")?;
            }
            for ex in &self.skip_examples {
                writeln!(f, "    e.g. {ex}")?;
            }
        }
        let counted = self.skips.to_string();
        if !counted.is_empty() {
            writeln!(f, "counted skips:")?;
            f.write_str(&counted)?;
        }
        if self.dropped > 0 {
            write!(f, "dropped records: {}", self.dropped)?;
            if let Some(report) = &self.report {
                write!(f, " (all in {})", report.display())?;
            }
            writeln!(f)?;
            for r in &self.first_dropped {
                writeln!(f, "  {r}")?;
            }
            if self.dropped > self.first_dropped.len() {
                writeln!(f, "  … and {} more", self.dropped - self.first_dropped.len())?;
            }
        }
        if let Some(l) = &self.first_lossy {
            writeln!(
                f,
                "scans losing more than half of their relationships (accepted): {}, e.g. scan {} ({} of {})",
                self.lossy_scans, l.scan, l.lost, l.total
            )?;
        }
        Ok(())
    }
}

/// A prepared cache folder.
#[derive(Debug, Clone)]
pub struct PreparedDataset {
    pub dir: PathBuf,
    pub config: PrepConfig,
    pub summary: PrepSummary,
}

#[derive(Serialize, Deserialize)]
struct Manifest {
    format_version: u32,
    key: String,
    config: PrepConfig,
    summary: PrepSummary,
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> PrepError + '_ {
    move |source| PrepError::Io { path: path.to_path_buf(), source }
}

fn split_file(dir: &Path, split: Split) -> PathBuf {
    dir.join(format!("{}.samples", split.name()))
}

impl PreparedDataset {
    /// Opens a complete cache folder (one with `manifest.json`).
    pub fn open(dir: &Path) -> Result<Self, PrepError> {
        let (mut m, _) = read_manifest(dir)?;
        m.summary.report = Some(dir.join(REPORT_FILE));
        Ok(PreparedDataset { dir: dir.to_path_buf(), config: m.config, summary: m.summary })
    }

    /// All samples of one split, in scan-id order. Every caller needs the split's scans (to
    /// train, validate or evaluate on), so an empty split is an error naming the file that lists
    /// it; a dataset may well have one (3DSSG has no test split) as long as no command uses it.
    pub fn load_split(&self, split: Split) -> Result<Vec<SceneSample>, PrepError> {
        let path = split_file(&self.dir, split);
        let bytes = std::fs::read(&path).map_err(io_err(&path))?;
        let samples = decode_samples(&bytes, &path)?;
        if samples.is_empty() {
            let name = split.name();
            return Err(PrepError::EmptySplit {
                // a cache written before split_files existed: its manifest
                file: self.summary.split_files.get(name).cloned().unwrap_or_else(|| self.dir.join(MANIFEST)),
                split: name,
                listed: self.summary.splits.get(name).map_or(0, |s| s.scans_listed),
            });
        }
        Ok(samples)
    }
}

fn read_manifest(dir: &Path) -> Result<(Manifest, PathBuf), PrepError> {
    let path = dir.join(MANIFEST);
    let m: Manifest = crate::readers::read_json(&path)?;
    if m.format_version != FORMAT_VERSION {
        return Err(PrepError::Cache {
            path,
            msg: format!("format version {} (expected {FORMAT_VERSION})", m.format_version),
        });
    }
    Ok((m, path))
}

// ---------------------------------------------------------------- binary samples

fn put_u64(b: &mut Vec<u8>, v: usize) {
    b.extend_from_slice(&(v as u64).to_le_bytes());
}

macro_rules! put_vec {
    ($b:expr, $v:expr) => {{
        put_u64($b, $v.len());
        for x in $v.iter() {
            $b.extend_from_slice(&x.to_le_bytes());
        }
    }};
}

/// Encodes samples in the `.samples` format (module docs).
pub fn encode_samples(samples: &[SceneSample]) -> Vec<u8> {
    let mut b = Vec::new();
    b.extend_from_slice(MAGIC);
    b.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    put_u64(&mut b, samples.len());
    for s in samples {
        put_u64(&mut b, s.scan_id.len());
        b.extend_from_slice(s.scan_id.as_bytes());
        for v in [s.channels, s.points_per_object, s.points_per_union, s.n_predicates] {
            put_u64(&mut b, v);
        }
        put_vec!(&mut b, s.object_ids);
        put_vec!(&mut b, s.object_points);
        put_vec!(&mut b, s.object_context);
        let edges: Vec<u32> = s.edges.iter().flatten().copied().collect();
        put_vec!(&mut b, edges);
        put_vec!(&mut b, s.union_points);
        put_vec!(&mut b, s.union_context);
        put_vec!(&mut b, s.edge_descriptor);
        put_vec!(&mut b, s.object_labels);
        put_vec!(&mut b, s.predicate_targets);
        let t: Vec<u32> = s.gt_triplets.iter().flatten().copied().collect();
        put_vec!(&mut b, t);
    }
    b
}

struct Reader<'a> {
    b: &'a [u8],
    pos: usize,
    path: &'a Path,
}

impl Reader<'_> {
    fn err(&self, msg: impl fmt::Display) -> PrepError {
        PrepError::Cache { path: self.path.to_path_buf(), msg: format!("byte offset {}: {msg}", self.pos) }
    }
    /// The next `n` bytes, which hold `what` (named in the error of a cut file).
    fn take(&mut self, n: usize, what: &str) -> Result<&[u8], PrepError> {
        if self.b.len() - self.pos < n {
            return Err(self.err(format!(
                "truncated: expected {n} bytes of {what}, found {} before the end of the file at byte {} \
                 (incomplete copy? remove the cache folder and rerun `ksgn prep`)",
                self.b.len() - self.pos,
                self.b.len()
            )));
        }
        let s = &self.b[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    fn u64(&mut self, what: &str) -> Result<usize, PrepError> {
        let v = u64::from_le_bytes(self.take(8, what)?.try_into().unwrap());
        usize::try_from(v).map_err(|_| self.err(format!("{what}: expected a count, found {v}")))
    }
}

macro_rules! get_vec {
    ($r:expr, $t:ty, $scan:expr, $field:literal) => {{
        let what = format!("scan {}'s {}", $scan, $field);
        let n = $r.u64(&format!("the length of {what}"))?;
        let size = std::mem::size_of::<$t>();
        let bytes = $r
            .take(n.checked_mul(size).ok_or_else(|| $r.err(format!("{what}: expected a length, found {n}")))?, &what)?;
        bytes.chunks_exact(size).map(|c| <$t>::from_le_bytes(c.try_into().unwrap())).collect::<Vec<$t>>()
    }};
}

/// Decodes a `.samples` buffer; `path` names it in errors. Every sample's shapes are checked.
pub fn decode_samples(bytes: &[u8], path: &Path) -> Result<Vec<SceneSample>, PrepError> {
    let mut r = Reader { b: bytes, pos: 0, path };
    let magic = r.take(8, "the file's magic number")?;
    if magic != MAGIC {
        return Err(PrepError::Cache {
            path: path.to_path_buf(),
            msg: format!(
                "byte offset 0: not a ksgn samples file: expected the magic {:?}, found {:?}",
                String::from_utf8_lossy(MAGIC),
                String::from_utf8_lossy(magic)
            ),
        });
    }
    let version = u32::from_le_bytes(r.take(4, "the format version")?.try_into().unwrap());
    if version != FORMAT_VERSION {
        return Err(r.err(format!("format version {version} (expected {FORMAT_VERSION})")));
    }
    let count = r.u64("the sample count")?;
    let mut out = Vec::with_capacity(count.min(1 << 16));
    for i in 0..count {
        let sample = format!("sample {i} of {count}");
        let n = r.u64(&format!("{sample}'s scan id length"))?;
        let scan_id = String::from_utf8(r.take(n, &format!("{sample}'s scan id"))?.to_vec())
            .map_err(|_| r.err(format!("{sample}: scan id is not UTF-8")))?;
        let id = &scan_id;
        let (channels, points_per_object, points_per_union, n_predicates) = (
            r.u64(&format!("scan {id}'s channel count"))?,
            r.u64(&format!("scan {id}'s points per object"))?,
            r.u64(&format!("scan {id}'s points per union"))?,
            r.u64(&format!("scan {id}'s predicate count"))?,
        );
        let object_ids = get_vec!(r, u32, id, "object ids");
        let object_points = get_vec!(r, f32, id, "object points");
        let object_context = get_vec!(r, f32, id, "object context");
        let edges_flat = get_vec!(r, u32, id, "edges");
        let union_points = get_vec!(r, f32, id, "union points");
        let union_context = get_vec!(r, f32, id, "union context");
        let edge_descriptor = get_vec!(r, f32, id, "edge descriptors");
        let object_labels = get_vec!(r, i64, id, "object labels");
        let predicate_targets = get_vec!(r, f32, id, "predicate targets");
        let t_flat = get_vec!(r, u32, id, "ground-truth triplets");
        if edges_flat.len() % 2 != 0 || t_flat.len() % 3 != 0 {
            return Err(r.err(format!("scan {scan_id}: edge or triplet array of odd length")));
        }
        let s = SceneSample {
            scan_id,
            object_ids,
            channels,
            points_per_object,
            points_per_union,
            object_points,
            object_context,
            edges: edges_flat.chunks_exact(2).map(|c| [c[0], c[1]]).collect(),
            union_points,
            union_context,
            edge_descriptor,
            object_labels,
            predicate_targets,
            n_predicates,
            gt_triplets: t_flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
        };
        s.check_shapes().map_err(|m| r.err(m))?;
        out.push(s);
    }
    if r.pos != bytes.len() {
        return Err(r.err(format!(
            "expected the end of the file after the last of {count} samples, found {} more bytes",
            bytes.len() - r.pos
        )));
    }
    Ok(out)
}

// ---------------------------------------------------------------- dataset

/// Where a dataset's files are. The 3RScan download holds the scan folders
/// (`<scans>/<scan_id>/labels.instances.annotated.v2.ply`, `semseg.v2.json`) and `3RScan.json`;
/// the 3DSSG download holds the annotations (`relationships.json` or
/// `relationships_{train,validation}.json`, and the split lists `*_scans.txt` where present).
/// Both may be one folder (what `ksgn synth` writes): `From<&Path>` gives that.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DatasetRoots {
    pub scans: PathBuf,
    pub annotations: PathBuf,
}

impl DatasetRoots {
    /// Separate roots; `annotations = None` means both in `scans`.
    pub fn new(scans: &Path, annotations: Option<&Path>) -> DatasetRoots {
        DatasetRoots { scans: scans.to_path_buf(), annotations: annotations.unwrap_or(scans).to_path_buf() }
    }

    /// `3RScan.json`: in the scans root (3RScan's own file), else beside the annotations.
    pub fn scenes_file(&self) -> PathBuf {
        let in_scans = self.scans.join(SCENES_FILE);
        if in_scans.exists() || self.annotations == self.scans {
            in_scans
        } else {
            self.annotations.join(SCENES_FILE)
        }
    }
}

impl From<&Path> for DatasetRoots {
    fn from(root: &Path) -> DatasetRoots {
        DatasetRoots::new(root, None)
    }
}

impl From<&PathBuf> for DatasetRoots {
    fn from(root: &PathBuf) -> DatasetRoots {
        DatasetRoots::new(root, None)
    }
}

impl From<&DatasetRoots> for DatasetRoots {
    fn from(roots: &DatasetRoots) -> DatasetRoots {
        roots.clone()
    }
}

/// Where the splits of a dataset root come from.
enum SplitSource {
    /// The split files of this root (those that exist; an absent one is an empty split).
    Files(PathBuf),
    /// `3RScan.json` (no split file exists).
    Scenes(PathBuf),
}

impl SplitSource {
    /// The split files (in the annotations root) if any exists, else `3RScan.json`.
    fn of(roots: &DatasetRoots) -> Result<SplitSource, PrepError> {
        let root = &roots.annotations;
        if Split::ALL.iter().any(|s| root.join(s.scans_file()).exists()) {
            Ok(SplitSource::Files(root.to_path_buf()))
        } else if roots.scenes_file().exists() {
            Ok(SplitSource::Scenes(roots.scenes_file()))
        } else {
            Err(PrepError::Dataset {
                root: roots.scans.clone(),
                msg: if roots.annotations == roots.scans {
                    format!("no split files ({}, …) and no {SCENES_FILE}", Split::Train.scans_file())
                } else {
                    format!(
                        "no split files ({}, …) in {} and no {SCENES_FILE} in either root",
                        Split::Train.scans_file(),
                        root.display()
                    )
                },
            })
        }
    }

    /// The file that lists the scans of `split`.
    fn file(&self, split: Split) -> PathBuf {
        match self {
            SplitSource::Files(root) => root.join(split.scans_file()),
            SplitSource::Scenes(path) => path.clone(),
        }
    }
}

/// Scans of the dataset with their split: the split files if any exists, else `3RScan.json`.
///
/// A scan listed twice (in one split file or in two, or twice in `3RScan.json`) is an error, and
/// so is a split file naming a scan without a folder. A `3RScan.json` scan without a folder is
/// not: that file indexes all of 3RScan, of which a dataset root may hold a part; prep counts it
/// as a skipped scan.
pub fn list_scans(roots: impl Into<DatasetRoots>) -> Result<Vec<(Split, String)>, PrepError> {
    let roots: DatasetRoots = roots.into();
    let root = &roots.scans;
    let source = SplitSource::of(&roots)?;
    let listed: Vec<(Split, ListedScan)> = match &source {
        SplitSource::Files(_) => {
            let mut listed = Vec::new();
            for split in Split::ALL {
                let file = source.file(split);
                if file.exists() {
                    listed.extend(read_split_file(&file)?.into_iter().map(|l| (split, l)));
                }
            }
            check_listed_once(listed.iter().map(|(_, l)| l))?;
            if let Some((_, l)) = listed.iter().find(|(_, l)| !root.join(&l.id).is_dir()) {
                return Err(PrepError::MissingScan {
                    listing: l.listing.clone(),
                    scan: l.id.clone(),
                    dir: root.join(&l.id),
                });
            }
            listed
        }
        SplitSource::Scenes(path) => splits_from_scenes(&read_scenes(path)?, path)?,
    };
    let mut out: Vec<(Split, String)> = listed.into_iter().map(|(split, l)| (split, l.id)).collect();
    out.sort();
    Ok(out)
}

/// Every rescan of `3RScan.json` by id, with its rescan-to-reference transform where the file
/// gives one (empty without the file): prep moves each rescan into its reference scan's frame
/// ([`crate::prep::align_to_reference`]), `ksgn check-data` counts them.
pub(crate) fn rescans(roots: &DatasetRoots) -> Result<HashMap<String, Option<[f64; 16]>>, PrepError> {
    let path = roots.scenes_file();
    if !path.exists() {
        return Ok(HashMap::new());
    }
    Ok(read_scenes(&path)?.iter().flat_map(|s| s.scans.iter().map(|r| (r.reference.clone(), r.transform))).collect())
}

/// Where one tuple of a merged [`ScanRelationships`] is: `files[file]`, `scans[entry]`,
/// `relationships[index]`.
#[derive(Debug, Clone, Copy)]
struct TupleOrigin {
    file: usize,
    entry: usize,
    index: usize,
}

/// The relationships of a dataset root, per scan, with the origin of every tuple (a scan's tuples
/// may come from several entries and files).
struct Relationships {
    files: Vec<PathBuf>,
    by_scan: HashMap<String, (ScanRelationships, Vec<TupleOrigin>)>,
}

/// The relationships files of the annotations root: the full `relationships.json`, else the
/// 3DSSG_subset files that exist (none: empty).
pub(crate) fn relationships_files(roots: &DatasetRoots) -> Vec<PathBuf> {
    let full = roots.annotations.join(RELATIONSHIPS_FILE);
    if full.exists() {
        vec![full]
    } else {
        SUBSET_FILES.iter().map(|f| roots.annotations.join(f)).filter(|p| p.exists()).collect()
    }
}

/// Relationships per scan: the full `relationships.json`, else the 3DSSG_subset files merged
/// ([`relationships_files`]).
fn load_relationships(roots: &DatasetRoots) -> Result<Relationships, PrepError> {
    let files = relationships_files(roots);
    if files.is_empty() {
        return Err(PrepError::Dataset {
            root: roots.annotations.clone(),
            msg: format!("no {RELATIONSHIPS_FILE} (nor {})", SUBSET_FILES.join(", ")),
        });
    }
    let mut by_scan: HashMap<String, (ScanRelationships, Vec<TupleOrigin>)> = HashMap::new();
    for (file, f) in files.iter().enumerate() {
        for (entry_index, entry) in read_relationships(f)?.scans.into_iter().enumerate() {
            let origins = (0..entry.relationships.len()).map(|index| TupleOrigin { file, entry: entry_index, index });
            match by_scan.get_mut(&entry.scan) {
                Some((e, o)) => {
                    e.relationships.extend(entry.relationships);
                    o.extend(origins);
                }
                None => {
                    let origins = origins.collect();
                    by_scan.insert(
                        entry.scan.clone(),
                        (ScanRelationships { split: None, objects: None, ..entry }, origins),
                    );
                }
            }
        }
    }
    Ok(Relationships { files, by_scan })
}

/// Content hashes of input files, remembered by (path, size, modification time) in
/// `<cache root>/fingerprints.tsv`, so a key costs one read of each file only when it is new or
/// changed, while the key itself depends on contents alone: a dataset copied, moved or cloned
/// afresh (new modification times) keys as before and finds its prepared samples.
#[derive(Debug, Default)]
pub struct ContentHashes {
    known: HashMap<PathBuf, (u64, u128, String)>,
    changed: bool,
}

/// The memo file of [`ContentHashes`] in a cache root.
pub const FINGERPRINTS_FILE: &str = "fingerprints.tsv";

impl ContentHashes {
    /// The memo of `cache_root` (empty when absent or unreadable: it is only a shortcut).
    pub fn load(cache_root: &Path) -> ContentHashes {
        let text = std::fs::read_to_string(cache_root.join(FINGERPRINTS_FILE)).unwrap_or_default();
        let known = text
            .lines()
            .filter_map(|l| {
                let mut f = l.split('\t');
                let (path, len, mtime, hash) = (f.next()?, f.next()?.parse().ok()?, f.next()?.parse().ok()?, f.next()?);
                Some((PathBuf::from(path), (len, mtime, hash.to_string())))
            })
            .collect();
        ContentHashes { known, changed: false }
    }

    /// Writes the memo back when it learnt something (atomically; a failure only costs rehashing).
    pub fn save(&self, cache_root: &Path) {
        if !self.changed || std::fs::create_dir_all(cache_root).is_err() {
            return;
        }
        let mut lines: Vec<String> = self
            .known
            .iter()
            .map(|(p, (len, mtime, hash))| format!("{}\t{len}\t{mtime}\t{hash}", p.display()))
            .collect();
        lines.sort();
        let _ = ksgn_plumbing::write_atomic(&cache_root.join(FINGERPRINTS_FILE), (lines.join("\n") + "\n").as_bytes());
    }

    /// The SHA-256 of `path`'s content (hex), `None` when it does not exist.
    fn of(&mut self, path: &Path) -> Option<String> {
        let m = std::fs::metadata(path).ok()?;
        let mtime =
            m.modified().ok().and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok()).map_or(0, |d| d.as_nanos());
        let abs = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
        if let Some((len, t, hash)) = self.known.get(&abs) {
            if *len == m.len() && *t == mtime {
                return Some(hash.clone());
            }
        }
        let mut h = Sha256::new();
        let mut file = std::fs::File::open(path).ok()?;
        std::io::copy(&mut file, &mut h).ok()?;
        let hash = hex::encode(h.finalize());
        self.known.insert(abs, (m.len(), mtime, hash.clone()));
        self.changed = true;
        Some(hash)
    }
}

fn file_fingerprint(h: &mut Sha256, path: &Path, hashes: &mut ContentHashes) {
    h.update(path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default().as_bytes());
    match hashes.of(path) {
        Some(content) => h.update(content.as_bytes()),
        None => h.update(b"absent"),
    }
}

/// Cache key of a dataset under a config (hex SHA-256): the file names and contents of every
/// input file ([`ContentHashes`]) wherever they are, so one root and the same files in two roots
/// key alike, and so does a copy of the dataset elsewhere.
pub fn cache_key(
    roots: impl Into<DatasetRoots>,
    cfg: &PrepConfig,
    scans: &[(Split, String)],
    hashes: &mut ContentHashes,
) -> String {
    let roots: DatasetRoots = roots.into();
    let root = &roots.scans;
    let mut h = Sha256::new();
    h.update(FORMAT_VERSION.to_le_bytes());
    h.update(cfg.hash().as_bytes());
    let mut root_files: Vec<String> = Split::ALL
        .iter()
        .map(|s| s.scans_file())
        .chain([SCENES_FILE.to_string(), RELATIONSHIPS_FILE.to_string()])
        .collect();
    root_files.extend(SUBSET_FILES.iter().map(|s| s.to_string()));
    for f in root_files {
        let path = if f == SCENES_FILE { roots.scenes_file() } else { roots.annotations.join(f) };
        file_fingerprint(&mut h, &path, hashes);
    }
    for (split, id) in scans {
        h.update(split.name().as_bytes());
        h.update(id.as_bytes());
        file_fingerprint(&mut h, &root.join(id).join(PLY_FILE), hashes);
        file_fingerprint(&mut h, &root.join(id).join(SEMSEG_FILE), hashes);
    }
    hex::encode(h.finalize())
}

/// Why one scan was not used, and its records dropped on the way.
struct ScanFailure {
    reason: &'static str,
    message: String,
    dropped: Vec<DroppedRecord>,
}

/// One used scan: its sample, counts, dropped records and whether it lost most relationships.
struct ScanOutcome {
    sample: SceneSample,
    skips: ScanSkips,
    dropped: Vec<DroppedRecord>,
    lossy: Option<LossyScan>,
    /// What the setting left out of the scan, named.
    left_out: Vec<LeftOutRecord>,
}

fn process_scan(
    root: &Path,
    id: &str,
    rels: &Relationships,
    cfg: &PrepConfig,
    alignment: Option<&[f64; 16]>,
) -> Result<ScanOutcome, ScanFailure> {
    let dir = root.join(id);
    let fail = |reason, message: String| Err(ScanFailure { reason, message, dropped: Vec::new() });
    if !dir.is_dir() {
        return fail("missing scan folder", dir.display().to_string());
    }
    if !dir.join(PLY_FILE).exists() {
        return fail("missing PLY", dir.join(PLY_FILE).display().to_string());
    }
    if !dir.join(SEMSEG_FILE).exists() {
        return fail("missing semseg.v2.json", dir.join(SEMSEG_FILE).display().to_string());
    }
    let scan_rels = rels.by_scan.get(id);
    match sample_scan_with_drops(&dir, scan_rels.map(|r| &r.0), cfg, alignment) {
        Ok((s, _, drops)) if s.n_objects() < 2 => Err(ScanFailure {
            reason: "fewer than 2 objects",
            message: format!(
                "{}: scan {id}: {} usable object(s) {:?} (objects need a semseg label in the setting and {} points)",
                dir.join(PLY_FILE).display(),
                s.n_objects(),
                s.object_ids,
                cfg.min_object_points
            ),
            dropped: name_drops(&dir, id, rels, &drops, DropAction::ScanSkipped),
        }),
        Ok((sample, skips, drops)) => {
            let dropped = name_drops(&dir, id, rels, &drops, DropAction::Dropped);
            let total = scan_rels.map_or(0, |r| r.0.relationships.len());
            let first_rel = dropped.iter().find(|r| r.relationship.is_some());
            let lossy = LossyScan::of(id, drops.relationships.len(), total, first_rel);
            let left_out = name_left_out(id, rels, &drops);
            Ok(ScanOutcome { sample, skips, dropped, lossy, left_out })
        }
        Err(e @ PrepError::Ply(_)) => fail("unreadable PLY", e.to_string()),
        Err(e @ PrepError::Read(_)) => fail("unreadable semseg.v2.json", e.to_string()),
        Err(e) => fail("invalid scan", e.to_string()),
    }
}

/// The records of one scan's drops, named by file and position.
fn name_drops(
    dir: &Path,
    scan: &str,
    rels: &Relationships,
    drops: &crate::drops::ScanDrops,
    action: DropAction,
) -> Vec<DroppedRecord> {
    let ply = dir.join(PLY_FILE);
    let vertices = drops.nonfinite_vertices.iter().map(|v| DroppedRecord {
        file: ply.clone(),
        scan: scan.to_string(),
        position: RecordPosition::Vertex { index: v.index, at: v.pos },
        kind: crate::drops::DropKind::NonFiniteVertex,
        relationship: None,
        action,
    });
    let tuples = rels.by_scan.get(scan).into_iter().flat_map(|(r, origins)| {
        drops.relationships.iter().map(move |d| {
            let o = origins[d.index];
            DroppedRecord {
                file: rels.files[o.file].clone(),
                scan: scan.to_string(),
                position: RecordPosition::Relationship { entry: o.entry, index: o.index },
                kind: d.kind.clone(),
                relationship: Some((&r.relationships[d.index]).into()),
                action,
            }
        })
    });
    vertices.chain(tuples).collect()
}

/// What the setting left out of one scan, a relationship named by its file and position.
fn name_left_out(scan: &str, rels: &Relationships, drops: &crate::drops::ScanDrops) -> Vec<LeftOutRecord> {
    let scan_rels = rels.by_scan.get(scan);
    drops
        .left_out
        .iter()
        .map(|l| {
            let tuple = l.tuple.and_then(|i| scan_rels.map(|(r, origins)| (&r.relationships[i], origins[i])));
            LeftOutRecord {
                scan: scan.to_string(),
                object_id: l.object_id,
                kind: l.kind.clone(),
                file: tuple.map(|(_, o)| rels.files[o.file].clone()),
                position: tuple.map(|(_, o)| RecordPosition::Relationship { entry: o.entry, index: o.index }),
                relationship: tuple.map(|(t, _)| t.into()),
            }
        })
        .collect()
}

/// Prepares (or reuses) the cache of `data_root` under `cfg` in `cache_root`, under the default
/// [`DropPolicy`] (lossy scans refused, other drops reported).
///
/// Scans are processed in parallel on the current rayon pool; scans that cannot be used are
/// counted by reason in the summary (with the first error messages), never silently dropped.
pub fn prepare(
    data_root: impl Into<DatasetRoots>,
    cfg: &PrepConfig,
    cache_root: &Path,
    progress: bool,
) -> Result<PreparedDataset, PrepError> {
    prepare_with(data_root, cfg, cache_root, progress, DropPolicy::default())
}

/// [`prepare`] under `policy`: a refused drop is an error before anything is written, and a
/// reused cache is checked again (the policy is not part of the key).
pub fn prepare_with(
    data_root: impl Into<DatasetRoots>,
    cfg: &PrepConfig,
    cache_root: &Path,
    progress: bool,
    policy: DropPolicy,
) -> Result<PreparedDataset, PrepError> {
    cfg.validate()?;
    let roots: DatasetRoots = data_root.into();
    let start = std::time::Instant::now();
    let scans = list_scans(&roots)?;
    let source = SplitSource::of(&roots)?;
    let mut hashes = ContentHashes::load(cache_root);
    let key = cache_key(&roots, cfg, &scans, &mut hashes);
    let dir = cache_root.join(format!("{}-{}", cfg.setting.name(), &key[..16]));
    if let Ok((m, _)) = read_manifest(&dir) {
        if m.key == key && m.config == *cfg {
            let mut summary = m.summary;
            summary.from_cache = true;
            summary.report = Some(dir.join(REPORT_FILE));
            summary.check(policy)?;
            hashes.save(cache_root);
            return Ok(PreparedDataset { dir, config: m.config, summary });
        }
    }
    let rels = load_relationships(&roots)?;
    let rescans = rescans(&roots)?;

    let bar = if progress { ProgressBar::new(scans.len() as u64) } else { ProgressBar::hidden() };
    bar.set_style(
        ProgressStyle::with_template("prep {bar:40} {pos}/{len} scans {elapsed_precise} eta {eta}")
            .expect("valid progress template"),
    );
    let results: Vec<(Split, Result<ScanOutcome, ScanFailure>)> = scans
        .par_iter()
        .map(|(split, id)| {
            let r = process_scan(&roots.scans, id, &rels, cfg, rescans.get(id).and_then(Option::as_ref));
            bar.inc(1);
            (*split, r)
        })
        .collect();
    bar.finish_and_clear();

    let split_files = Split::ALL.iter().map(|&s| (s.name().to_string(), source.file(s))).collect();
    let mut summary = PrepSummary { setting: Some(cfg.setting), split_files, ..Default::default() };
    let mut per_split: BTreeMap<Split, Vec<SceneSample>> = Split::ALL.iter().map(|&s| (s, Vec::new())).collect();
    let mut report = PrepReport::default();
    for (split, r) in results {
        let ss = summary.splits.entry(split.name().to_string()).or_default();
        ss.scans_listed += 1;
        match r {
            Ok(ScanOutcome { sample, skips, dropped, lossy, left_out }) => {
                report.dropped.extend(dropped);
                report.left_out.extend(left_out);
                report.lossy_scans.extend(lossy);
                ss.scans_used += 1;
                ss.objects += sample.n_objects();
                ss.edges += sample.n_edges();
                ss.positive_edges += sample
                    .predicate_targets
                    .chunks(sample.n_predicates.max(1))
                    .filter(|t| t.iter().any(|&v| v > 0.0))
                    .count();
                ss.gt_triplets += sample.gt_triplets.len();
                ss.object_points += sample.n_objects() * sample.points_per_object;
                summary.skips.add(&skips);
                per_split.get_mut(&split).expect("all splits present").push(sample);
            }
            Err(f) => {
                report.dropped.extend(f.dropped);
                *summary.scans_skipped.entry(f.reason.to_string()).or_default() += 1;
                if summary.skip_examples.len() < MAX_EXAMPLES {
                    summary.skip_examples.push(f.message);
                }
            }
        }
    }
    summary.dropped = report.dropped.len();
    summary.first_dropped = report.dropped.iter().take(MAX_DROPPED_LISTED).cloned().collect();
    summary.lossy_scans = report.lossy_scans.len();
    summary.first_lossy = report.lossy_scans.first().cloned();
    summary.report = Some(dir.join(REPORT_FILE));
    summary.seconds = start.elapsed().as_secs_f64();
    // An empty cache is not a result: with no usable scan, fail before anything is written.
    if summary.splits.values().all(|s| s.scans_used == 0) {
        let listed: usize = summary.splits.values().map(|s| s.scans_listed).sum();
        let first = summary.skip_examples.first().map(String::as_str).unwrap_or("no scan listed");
        return Err(PrepError::Dataset {
            root: roots.scans.clone(),
            msg: format!("no usable scan ({listed} listed); first skip: {first}"),
        });
    }

    summary.check(policy)?;

    // Atomic publication: build in a temporary sibling, manifest last, then rename.
    std::fs::create_dir_all(cache_root).map_err(io_err(cache_root))?;
    let tmp = cache_root.join(format!(".tmp-{}-{}", &key[..16], std::process::id()));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(io_err(&tmp))?;
    }
    let manifest = Manifest { format_version: FORMAT_VERSION, key, config: cfg.clone(), summary: summary.clone() };
    let written = (|| -> Result<(), PrepError> {
        std::fs::create_dir_all(&tmp).map_err(io_err(&tmp))?;
        for (split, samples) in &per_split {
            ksgn_plumbing::write_atomic(&split_file(&tmp, *split), &encode_samples(samples))?;
        }
        let report = serde_json::to_vec_pretty(&report).expect("report serialises");
        ksgn_plumbing::write_atomic(&tmp.join(REPORT_FILE), &report)?;
        let json = serde_json::to_vec_pretty(&manifest).expect("manifest serialises");
        Ok(ksgn_plumbing::write_atomic(&tmp.join(MANIFEST), &json)?)
    })();
    if written.is_err() {
        // a full disk should not stay full of half a cache
        let _ = std::fs::remove_dir_all(&tmp);
    }
    written?;
    if dir.exists() {
        std::fs::remove_dir_all(&dir).map_err(io_err(&dir))?;
    }
    std::fs::rename(&tmp, &dir).map_err(io_err(&dir))?;
    // Only beside a cache that exists: a refused run writes nothing.
    hashes.save(cache_root);
    Ok(PreparedDataset { dir, config: cfg.clone(), summary })
}

/// [`prepare_with`] on a dedicated rayon pool of `threads` threads (`None` = the global pool).
pub fn prepare_with_threads(
    data_root: impl Into<DatasetRoots>,
    cfg: &PrepConfig,
    cache_root: &Path,
    progress: bool,
    threads: Option<usize>,
    policy: DropPolicy,
) -> Result<PreparedDataset, PrepError> {
    let data_root: DatasetRoots = data_root.into();
    match threads {
        None => prepare_with(&data_root, cfg, cache_root, progress, policy),
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n.max(1))
            .build()
            .map_err(|e| PrepError::Config(format!("thread pool: {e}")))?
            .install(|| prepare_with(&data_root, cfg, cache_root, progress, policy)),
    }
}

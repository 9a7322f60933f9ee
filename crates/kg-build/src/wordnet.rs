//! WordNet 3.0 database reader (`index.*`, `data.*`, `*.exc`; grammar of `wndb(5WN)`), NLTK-style
//! synset names, morphy lemmatisation and Wu-Palmer similarity computed exactly as NLTK 3.10.4
//! `Synset.wup_similarity` (default `simulate_root=True`), including its virtual `*ROOT*`.
//!
//! The whole database (28 MB of text) is read into compact per-synset records; only nouns and
//! verbs carry hypernyms, so adjectives/adverbs are loaded for name lookups only.

use crate::error::{KgError, Result};
use std::collections::{HashMap, HashSet, VecDeque};
use std::path::{Path, PathBuf};

/// Part of speech of a synset. `Satellite` is the adjective-satellite type `s`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Pos {
    Noun,
    Verb,
    Adj,
    Satellite,
    Adv,
}

impl Pos {
    pub fn from_char(c: char) -> Option<Pos> {
        Some(match c {
            'n' => Pos::Noun,
            'v' => Pos::Verb,
            'a' => Pos::Adj,
            's' => Pos::Satellite,
            'r' => Pos::Adv,
            _ => return None,
        })
    }
    pub fn as_char(self) -> char {
        match self {
            Pos::Noun => 'n',
            Pos::Verb => 'v',
            Pos::Adj => 'a',
            Pos::Satellite => 's',
            Pos::Adv => 'r',
        }
    }
    /// Satellites live in the adjective files and index.
    fn file_pos(self) -> Pos {
        if self == Pos::Satellite {
            Pos::Adj
        } else {
            self
        }
    }
    fn file_stem(self) -> &'static str {
        match self.file_pos() {
            Pos::Noun => "noun",
            Pos::Verb => "verb",
            Pos::Adj | Pos::Satellite => "adj",
            Pos::Adv => "adv",
        }
    }
}

/// Index of a synset inside a loaded [`WordNet`].
pub type SynsetId = u32;

#[derive(Debug, Clone)]
struct SynsetRec {
    pos: Pos,
    offset: u32,
    /// Lemmas in file order (lower-cased, adjective markers such as `(a)` removed).
    words: Vec<String>,
    /// `@` and `@i` targets (both count as IsA for depths and paths, as in NLTK).
    hypernyms: Vec<SynsetId>,
    /// Part / member / substance meronyms and holonyms (`%p %m %s #p #m #s`).
    parts: Vec<SynsetId>,
    gloss: String,
}

/// A loaded WordNet database.
#[derive(Debug)]
pub struct WordNet {
    pub dir: PathBuf,
    synsets: Vec<SynsetRec>,
    by_offset: HashMap<(Pos, u32), SynsetId>,
    /// (file pos, lemma) → synsets in sense order.
    index: HashMap<(Pos, String), Vec<SynsetId>>,
    /// (file pos, inflected form) → base forms (`*.exc`).
    exceptions: HashMap<(Pos, String), Vec<String>>,
}

/// The virtual root NLTK places above all top-level synsets when a root is needed.
const ROOT_NAME: &str = "*ROOT*";

/// A node of the hypernym graph as NLTK's Wu-Palmer sees it: a synset or the virtual root.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Node {
    Syn(SynsetId),
    Root,
}

fn read_lines(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| KgError::io(path, e))
}

/// Iterates `(line number 1-based, byte offset, line without '\n')`, failing on a CRLF line.
fn lines_checked<'a>(path: &'a Path, bytes: &'a [u8]) -> impl Iterator<Item = Result<(usize, usize, &'a str)>> + 'a {
    let mut pos = 0usize;
    let mut no = 0usize;
    std::iter::from_fn(move || {
        if pos >= bytes.len() {
            return None;
        }
        let start = pos;
        let end = bytes[start..].iter().position(|&b| b == b'\n').map_or(bytes.len(), |i| start + i);
        pos = end + 1;
        no += 1;
        let raw = &bytes[start..end];
        if raw.last() == Some(&b'\r') {
            return Some(Err(KgError::Crlf { file: path.to_path_buf(), line: no }));
        }
        Some(match std::str::from_utf8(raw) {
            Ok(s) => Ok((no, start, s)),
            Err(source) => Err(KgError::Utf8 { file: path.to_path_buf(), line: no, source }),
        })
    })
}

impl WordNet {
    /// Loads a WordNet 3.0 `dict` directory (e.g. `/usr/share/wordnet`).
    pub fn load(dir: &Path) -> Result<WordNet> {
        if !dir.join("data.noun").exists() {
            return Err(KgError::MissingSource(format!(
                "WordNet 3.0 database not found in {} (install Debian wordnet-base or pass --wordnet DIR)",
                dir.display()
            )));
        }
        let mut wn = WordNet {
            dir: dir.to_path_buf(),
            synsets: Vec::new(),
            by_offset: HashMap::new(),
            index: HashMap::new(),
            exceptions: HashMap::new(),
        };
        // Pointers are resolved after all data files are read (they cross files).
        let mut pending: Vec<(Pointers, Pointers)> = Vec::new();
        // (data file, line) of every synset, to name it in errors found after loading.
        let mut origin: Vec<(PathBuf, usize)> = Vec::new();
        for pos in [Pos::Noun, Pos::Verb, Pos::Adj, Pos::Adv] {
            let path = dir.join(format!("data.{}", pos.file_stem()));
            if !path.exists() && matches!(pos, Pos::Adj | Pos::Adv) {
                continue; // optional for similarity work
            }
            let bytes = read_lines(&path)?;
            for item in lines_checked(&path, &bytes) {
                let (no, byte, line) = item?;
                if line.starts_with("  ") || line.is_empty() {
                    continue; // licence header
                }
                let (rec, hyp, parts) = parse_data_line(&path, no, byte, line)?;
                let id = wn.synsets.len() as SynsetId;
                wn.by_offset.insert((rec.pos.file_pos(), rec.offset), id);
                wn.synsets.push(rec);
                pending.push((hyp, parts));
                origin.push((path.clone(), no));
            }
            let ipath = dir.join(format!("index.{}", pos.file_stem()));
            let ibytes = read_lines(&ipath)?;
            let mut index_lines = Vec::new();
            for item in lines_checked(&ipath, &ibytes) {
                let (no, _, line) = item?;
                if line.starts_with("  ") || line.is_empty() {
                    continue;
                }
                index_lines.push((no, line.to_string()));
            }
            for (no, line) in index_lines {
                let f: Vec<&str> = line.split(' ').filter(|s| !s.is_empty()).collect();
                let bad = |m: &str| KgError::parse(&ipath, no, m.to_string());
                if f.len() < 4 {
                    return Err(bad("index line has fewer than 4 fields"));
                }
                let synset_cnt: usize = f[2].parse().map_err(|_| bad("synset_cnt is not a number"))?;
                if f.len() < synset_cnt {
                    return Err(bad("index line shorter than its synset_cnt"));
                }
                let mut ids = Vec::with_capacity(synset_cnt);
                for off in &f[f.len() - synset_cnt..] {
                    let off: u32 = off.parse().map_err(|_| bad(&format!("synset offset '{off}' is not a number")))?;
                    let id = *wn
                        .by_offset
                        .get(&(pos, off))
                        .ok_or_else(|| bad(&format!("synset offset {off:08} not found in data.{}", pos.file_stem())))?;
                    ids.push(id);
                }
                wn.index.insert((pos, f[0].to_string()), ids);
            }
            let epath = dir.join(format!("{}.exc", pos.file_stem()));
            if epath.exists() {
                let ebytes = read_lines(&epath)?;
                for item in lines_checked(&epath, &ebytes) {
                    let (_, _, line) = item?;
                    let mut it = line.split(' ').filter(|s| !s.is_empty());
                    if let Some(form) = it.next() {
                        wn.exceptions.entry((pos, form.to_string())).or_default().extend(it.map(str::to_string));
                    }
                }
            }
        }
        for (id, (hyp, parts)) in pending.into_iter().enumerate() {
            let resolve = |v: Vec<(Pos, u32)>| -> Vec<SynsetId> {
                v.into_iter().filter_map(|(p, o)| wn.by_offset.get(&(p.file_pos(), o)).copied()).collect()
            };
            let h = resolve(hyp);
            let p = resolve(parts);
            wn.synsets[id].hypernyms = h;
            wn.synsets[id].parts = p;
        }
        // The depth and path computations walk hypernyms to a root: a cycle would never end.
        if let Some(s) = wn.hypernym_cycle() {
            let (file, line) = &origin[s as usize];
            return Err(KgError::parse(
                file,
                *line,
                format!("hypernym cycle: synset {:08} is its own ancestor", wn.synsets[s as usize].offset),
            ));
        }
        Ok(wn)
    }

    /// A synset whose hypernym pointer closes a cycle (iterative depth-first search), if any.
    fn hypernym_cycle(&self) -> Option<SynsetId> {
        // 0 = unvisited, 1 = on the current path, 2 = done.
        let mut state = vec![0u8; self.synsets.len()];
        for start in 0..self.synsets.len() {
            if state[start] != 0 {
                continue;
            }
            state[start] = 1;
            let mut stack: Vec<(SynsetId, usize)> = vec![(start as SynsetId, 0)];
            while let Some(top) = stack.last_mut() {
                let s = top.0;
                match self.synsets[s as usize].hypernyms.get(top.1).copied() {
                    Some(h) => {
                        top.1 += 1;
                        match state[h as usize] {
                            0 => {
                                state[h as usize] = 1;
                                stack.push((h, 0));
                            }
                            1 => return Some(s),
                            _ => {}
                        }
                    }
                    None => {
                        state[s as usize] = 2;
                        stack.pop();
                    }
                }
            }
        }
        None
    }

    pub fn n_synsets(&self) -> usize {
        self.synsets.len()
    }
    pub fn pos(&self, s: SynsetId) -> Pos {
        self.synsets[s as usize].pos
    }
    pub fn offset(&self, s: SynsetId) -> u32 {
        self.synsets[s as usize].offset
    }
    pub fn lemmas(&self, s: SynsetId) -> &[String] {
        &self.synsets[s as usize].words
    }
    pub fn gloss(&self, s: SynsetId) -> &str {
        &self.synsets[s as usize].gloss
    }
    /// `@` and `@i` targets.
    pub fn hypernyms(&self, s: SynsetId) -> &[SynsetId] {
        &self.synsets[s as usize].hypernyms
    }
    /// Part, member and substance meronyms and holonyms.
    pub fn part_relations(&self, s: SynsetId) -> &[SynsetId] {
        &self.synsets[s as usize].parts
    }

    /// NLTK synset name `<first lemma>.<pos>.<NN>` (NN = sense number of the synset in the index
    /// line of its first lemma).
    pub fn name(&self, s: SynsetId) -> String {
        let rec = &self.synsets[s as usize];
        let lemma = &rec.words[0];
        let sense = self
            .index
            .get(&(rec.pos.file_pos(), lemma.clone()))
            .and_then(|ids| ids.iter().position(|&x| x == s))
            .map_or(0, |i| i + 1);
        format!("{}.{}.{:02}", lemma, rec.pos.as_char(), sense)
    }

    /// Looks up an NLTK synset name such as `chair.n.01` or `stand.v.01`.
    pub fn synset(&self, name: &str) -> Option<SynsetId> {
        let mut parts = name.rsplitn(3, '.');
        let num: usize = parts.next()?.parse().ok()?;
        let pos = Pos::from_char(parts.next()?.chars().next()?)?;
        let lemma = parts.next()?.to_lowercase();
        let ids = self.index.get(&(pos.file_pos(), lemma))?;
        let id = *ids.get(num.checked_sub(1)?)?;
        // NLTK accepts `.a.` for satellites and the reverse; be as lenient.
        let p = self.pos(id);
        (p == pos || p.file_pos() == pos.file_pos()).then_some(id)
    }

    /// NLTK `morphy`: base forms of `form` (lower case, `_` for spaces) present in the index of `pos`,
    /// exceptions first, then the detachment rules.
    pub fn morphy(&self, form: &str, pos: Pos) -> Vec<String> {
        let pos = pos.file_pos();
        let form = form.to_lowercase().replace(' ', "_");
        let rules: &[(&str, &str)] = match pos {
            Pos::Noun => &[
                ("s", ""),
                ("ses", "s"),
                ("ves", "f"),
                ("xes", "x"),
                ("zes", "z"),
                ("ches", "ch"),
                ("shes", "sh"),
                ("men", "man"),
                ("ies", "y"),
            ],
            Pos::Verb => {
                &[("s", ""), ("ies", "y"), ("es", "e"), ("es", ""), ("ed", "e"), ("ed", ""), ("ing", "e"), ("ing", "")]
            }
            Pos::Adj | Pos::Satellite => &[("er", ""), ("est", ""), ("er", "e"), ("est", "e")],
            Pos::Adv => &[],
        };
        let mut candidates = vec![form.clone()];
        if let Some(exc) = self.exceptions.get(&(pos, form.clone())) {
            candidates.extend(exc.iter().cloned());
        } else {
            for (old, new) in rules {
                if let Some(stem) = form.strip_suffix(old) {
                    candidates.push(format!("{stem}{new}"));
                }
            }
        }
        let mut seen = HashSet::new();
        candidates
            .into_iter()
            .filter(|c| self.index.contains_key(&(pos, c.clone())) && seen.insert(c.clone()))
            .collect()
    }

    /// NLTK `wn.synsets(word, pos)`: synsets of every morphy base form, in sense order.
    pub fn synsets(&self, word: &str, pos: Pos) -> Vec<SynsetId> {
        let mut out = Vec::new();
        for lemma in self.morphy(word, pos) {
            for &id in &self.index[&(pos.file_pos(), lemma)] {
                if !out.contains(&id) {
                    out.push(id);
                }
            }
        }
        out
    }

    fn node_hypernyms(&self, n: Node) -> &[SynsetId] {
        match n {
            Node::Syn(s) => self.hypernyms(s),
            Node::Root => &[],
        }
    }
    fn node_name(&self, n: Node) -> String {
        match n {
            Node::Syn(s) => self.name(s),
            Node::Root => ROOT_NAME.to_string(),
        }
    }

    /// Longest hypernym chain to a root (a root has 0).
    pub fn max_depth(&self, s: SynsetId) -> usize {
        self.hypernyms(s).iter().map(|&h| self.max_depth(h) + 1).max().unwrap_or(0)
    }
    /// Shortest hypernym chain to a root.
    pub fn min_depth(&self, s: SynsetId) -> usize {
        self.hypernyms(s).iter().map(|&h| self.min_depth(h) + 1).min().unwrap_or(0)
    }
    fn node_min_depth(&self, n: Node) -> usize {
        match n {
            Node::Syn(s) => self.min_depth(s),
            Node::Root => 0,
        }
    }
    fn node_max_depth(&self, n: Node) -> usize {
        match n {
            Node::Syn(s) => self.max_depth(s),
            Node::Root => 0,
        }
    }

    /// The synset and all its `@`/`@i` ancestors.
    pub fn ancestors(&self, s: SynsetId) -> HashSet<SynsetId> {
        let mut seen = HashSet::new();
        let mut stack = vec![s];
        while let Some(x) = stack.pop() {
            if seen.insert(x) {
                stack.extend_from_slice(self.hypernyms(x));
            }
        }
        seen
    }

    /// NLTK `_shortest_hypernym_paths`: breadth-first distances to every ancestor (self = 0); with
    /// `simulate_root` the virtual root gets the **largest** distance + 1 (NLTK's quirk).
    fn shortest_hypernym_paths(&self, n: Node, simulate_root: bool) -> HashMap<Node, usize> {
        let mut path = HashMap::new();
        if n == Node::Root {
            path.insert(Node::Root, 0);
            return path;
        }
        let mut queue = VecDeque::from([(n, 0usize)]);
        while let Some((x, d)) = queue.pop_front() {
            if path.contains_key(&x) {
                continue;
            }
            path.insert(x, d);
            for &h in self.node_hypernyms(x) {
                queue.push_back((Node::Syn(h), d + 1));
            }
        }
        if simulate_root {
            let far = path.values().copied().max().unwrap_or(0);
            path.insert(Node::Root, far + 1);
        }
        path
    }

    fn shortest_path_distance(&self, a: Node, b: Node, simulate_root: bool) -> Option<usize> {
        if a == b {
            return Some(0);
        }
        let d1 = self.shortest_hypernym_paths(a, simulate_root);
        let d2 = self.shortest_hypernym_paths(b, simulate_root);
        d1.iter().filter_map(|(k, x)| d2.get(k).map(|y| x + y)).min()
    }

    /// Wu-Palmer similarity as NLTK 3.10.4 computes it (`simulate_root=True`): a virtual root is
    /// added unless both synsets are nouns; the LCS candidates are the common ancestors with the
    /// largest **min** depth (`use_min_depth=True`), sorted by name, `a` itself preferred;
    /// `depth = max_depth(LCS) + 1`; `len_k = shortest path(s_k → LCS) + depth`;
    /// `wup = 2·depth / (len_1 + len_2)`. `None` when no common ancestor exists.
    pub fn wup_similarity(&self, a: SynsetId, b: SynsetId) -> Option<f64> {
        let need_root = self.pos(a) != Pos::Noun || self.pos(b) != Pos::Noun;
        let anc_b = self.ancestors(b);
        let mut common: Vec<Node> =
            self.ancestors(a).into_iter().filter(|x| anc_b.contains(x)).map(Node::Syn).collect();
        if need_root {
            common.push(Node::Root);
        }
        let best = common.iter().map(|&n| self.node_min_depth(n)).max()?;
        let mut lcs: Vec<(String, Node)> =
            common.into_iter().filter(|&n| self.node_min_depth(n) == best).map(|n| (self.node_name(n), n)).collect();
        lcs.sort_by(|x, y| x.0.cmp(&y.0));
        let subsumer = if lcs.iter().any(|(_, n)| *n == Node::Syn(a)) { Node::Syn(a) } else { lcs[0].1 };
        let depth = self.node_max_depth(subsumer) + 1;
        let len1 = self.shortest_path_distance(Node::Syn(a), subsumer, need_root)? + depth;
        let len2 = self.shortest_path_distance(Node::Syn(b), subsumer, need_root)? + depth;
        Some(2.0 * depth as f64 / (len1 + len2) as f64)
    }
}

/// Pointer targets `(pos, offset)` of one synset, resolved once every data file is read.
type Pointers = Vec<(Pos, u32)>;

/// A data line: the synset, its hypernym pointers and its part pointers.
type DataLine = (SynsetRec, Pointers, Pointers);

fn parse_data_line(path: &Path, no: usize, byte: usize, line: &str) -> Result<DataLine> {
    let bad = |m: String| KgError::parse(path, no, m);
    let (body, gloss) = match line.find(" | ") {
        Some(i) => (&line[..i], line[i + 3..].trim_end().to_string()),
        None => (line.trim_end_matches(" |"), String::new()),
    };
    let f: Vec<&str> = body.split(' ').filter(|s| !s.is_empty()).collect();
    if f.len() < 6 {
        return Err(bad(format!("data line has {} fields, expected at least 6", f.len())));
    }
    let offset: u32 = f[0].parse().map_err(|_| bad(format!("synset offset '{}' is not a number", f[0])))?;
    if offset as usize != byte {
        return Err(bad(format!(
            "synset offset {offset:08} differs from the line's byte offset {byte} (file modified or re-encoded?)"
        )));
    }
    let pos = f[2].chars().next().and_then(Pos::from_char).ok_or_else(|| bad(format!("bad ss_type '{}'", f[2])))?;
    let w_cnt = usize::from_str_radix(f[3], 16).map_err(|_| bad(format!("w_cnt '{}' is not hex", f[3])))?;
    if w_cnt == 0 {
        return Err(bad("w_cnt is 0: a synset needs at least one lemma".into()));
    }
    // Each word takes two fields (lemma, lex_id); check before reserving anything.
    if w_cnt > (f.len() - 4) / 2 {
        return Err(bad(format!("w_cnt {w_cnt} words, but the line has only {} fields", f.len())));
    }
    let mut i = 4;
    let mut words = Vec::with_capacity(w_cnt);
    for _ in 0..w_cnt {
        let w = f.get(i).ok_or_else(|| bad("line ends inside its word list".into()))?;
        let w = w.split('(').next().unwrap_or(w); // adjective markers "(a)", "(p)", "(ip)"
        words.push(w.to_lowercase());
        i += 2;
    }
    let p_cnt: usize = f.get(i).and_then(|s| s.parse().ok()).ok_or_else(|| bad("missing pointer count".into()))?;
    i += 1;
    let mut hyp = Vec::new();
    let mut parts = Vec::new();
    for _ in 0..p_cnt {
        if i + 3 >= f.len() {
            return Err(bad("line ends inside its pointer list".into()));
        }
        let (sym, off, ppos) = (f[i], f[i + 1], f[i + 2]);
        let off: u32 = off.parse().map_err(|_| bad(format!("pointer offset '{off}' is not a number")))?;
        let ppos =
            ppos.chars().next().and_then(Pos::from_char).ok_or_else(|| bad(format!("bad pointer pos '{ppos}'")))?;
        match sym {
            "@" | "@i" => hyp.push((ppos, off)),
            "%p" | "%m" | "%s" | "#p" | "#m" | "#s" => parts.push((ppos, off)),
            _ => {}
        }
        i += 4;
    }
    Ok((SynsetRec { pos, offset, words, hypernyms: Vec::new(), parts: Vec::new(), gloss }, hyp, parts))
}

/// The default WordNet directory: `$KSGN_WORDNET`, else `/usr/share/wordnet` (Debian wordnet-base).
pub fn default_dir() -> PathBuf {
    std::env::var_os("KSGN_WORDNET").map(PathBuf::from).unwrap_or_else(|| PathBuf::from("/usr/share/wordnet"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn installed() -> Option<WordNet> {
        let dir = default_dir();
        if !dir.join("data.noun").exists() {
            ksgn_plumbing::setup_missing("WordNet test", &format!("WordNet at {}", dir.display()));
            return None;
        }
        Some(WordNet::load(&dir).expect("installed WordNet loads"))
    }

    #[test]
    fn wup_equals_nltk_on_wordnet_30() {
        let Some(wn) = installed() else { return };
        // Values printed by nltk 3.10.4 on WordNet 3.0 (docs/reference-implementations.md §6.3;
        // https://github.com/nltk/nltk/issues/2278 for cat/buy).
        let pairs = [
            ("dog.n.01", "cat.n.01", 0.857143),
            ("chair.n.01", "table.n.02", 0.842105),
            ("man.n.01", "woman.n.01", 0.666667),
            ("wear.v.01", "have.v.01", 0.5),
            ("stand.v.01", "lie.v.02", 0.333333),
            ("buy.v.01", "cat.n.01", 0.111111),
            ("cat.n.01", "buy.v.01", 0.111111),
            // NLTK quirk (https://github.com/nltk/nltk/issues/1030, logic unchanged in 3.10.4): the
            // LCS is picked by *min* depth, and canine.n.02 is "deeper" than dog.n.01 by that
            // measure, so wup(x, x) < 1.
            ("dog.n.01", "dog.n.01", 0.928571),
            ("chair.n.01", "chair.n.01", 1.0),
        ];
        for (a, b, want) in pairs {
            let (sa, sb) = (wn.synset(a).unwrap(), wn.synset(b).unwrap());
            let got = wn.wup_similarity(sa, sb).unwrap();
            assert!((got - want).abs() < 5e-7, "{a}–{b}: {got} vs {want}");
        }
    }

    #[test]
    fn names_offsets_and_morphy() {
        let Some(wn) = installed() else { return };
        let chair = wn.synset("chair.n.01").unwrap();
        assert_eq!(wn.offset(chair), 3001627);
        assert_eq!(wn.name(chair), "chair.n.01");
        assert_eq!(wn.name(wn.hypernyms(chair)[0]), "seat.n.03");
        assert_eq!(wn.name(wn.synset("entity.n.01").unwrap()), "entity.n.01");
        assert_eq!(wn.max_depth(wn.synset("carnivore.n.01").unwrap()), 11);
        assert_eq!(wn.morphy("books", Pos::Noun), vec!["book"]);
        // "shoes" is itself a lemma (as in NLTK's _morphy, the form comes first).
        assert_eq!(wn.morphy("shoes", Pos::Noun), vec!["shoes", "shoe"]);
        assert!(wn.morphy("men", Pos::Noun).contains(&"man".to_string()));
        assert_eq!(wn.name(wn.synsets("trousers", Pos::Noun)[0]), "trouser.n.01");
    }

    /// A miniature database in the real format (lines copied from WN 3.0, offsets recomputed).
    fn write_db(dir: &Path, crlf: bool) {
        let nl = if crlf { "\r\n" } else { "\n" };
        let header = "  1 This software and database is being provided to you, the LICENSEE, by  ";
        let mut data = format!("{header}{nl}");
        let root_off = data.len();
        let root = format!("{root_off:08} 03 n 01 entity 0 000 | that which is perceived{nl}");
        data.push_str(&root);
        let seat_off = data.len();
        data.push_str(&format!(
            "{seat_off:08} 06 n 01 seat 0 001 @ {root_off:08} n 0000 | furniture that is designed for sitting on{nl}"
        ));
        let chair_off = data.len();
        data.push_str(&format!(
            "{chair_off:08} 06 n 01 chair 0 001 @ {seat_off:08} n 0000 | a seat for one person{nl}"
        ));
        std::fs::write(dir.join("data.noun"), &data).unwrap();
        let index = format!(
            "{header}{nl}chair n 1 1 @ 1 0 {chair_off:08}{nl}entity n 1 1 ~ 1 1 {root_off:08}{nl}seat n 1 1 @ 1 0 {seat_off:08}{nl}"
        );
        std::fs::write(dir.join("index.noun"), index).unwrap();
        std::fs::write(dir.join("data.verb"), format!("{header}{nl}")).unwrap();
        std::fs::write(dir.join("index.verb"), format!("{header}{nl}")).unwrap();
        std::fs::write(dir.join("noun.exc"), format!("chairs chair{nl}")).unwrap();
    }

    #[test]
    fn miniature_database_parses() {
        let dir = tempfile::tempdir().unwrap();
        write_db(dir.path(), false);
        let wn = WordNet::load(dir.path()).unwrap();
        assert_eq!(wn.n_synsets(), 3);
        let chair = wn.synset("chair.n.01").unwrap();
        let seat = wn.synset("seat.n.01").unwrap();
        assert_eq!(wn.hypernyms(chair), &[seat]);
        assert_eq!(wn.gloss(chair), "a seat for one person");
        assert_eq!(wn.morphy("chairs", Pos::Noun), vec!["chair"]);
        // chair–seat: LCS seat (max_depth 1 → depth 2), lengths 1+2 and 0+2 → 4/5.
        assert!((wn.wup_similarity(chair, seat).unwrap() - 0.8).abs() < 1e-12);
    }

    /// Rewrites one data.noun line of the miniature database (offsets kept: same length).
    fn patch_data(dir: &Path, from: &str, to: &str) {
        assert_eq!(from.len(), to.len());
        let p = dir.join("data.noun");
        let text = std::fs::read_to_string(&p).unwrap();
        assert!(text.contains(from));
        std::fs::write(&p, text.replacen(from, to, 1)).unwrap();
    }

    #[test]
    fn hypernym_cycle_is_rejected_at_load() {
        let dir = tempfile::tempdir().unwrap();
        write_db(dir.path(), false);
        // entity (line 2) gets a hypernym: chair → seat → entity → chair.
        let data = std::fs::read_to_string(dir.path().join("data.noun")).unwrap();
        let chair_off = data.lines().nth(3).unwrap()[..8].to_string();
        patch_data(dir.path(), "0 000 | that which is perceived", &format!("0 001 @ {chair_off} n 0000 | abcde"));
        let err = WordNet::load(dir.path()).unwrap_err().to_string();
        assert!(err.contains("data.noun:") && err.contains("hypernym cycle"), "{err}");
    }

    #[test]
    fn bad_word_counts_are_rejected_at_load() {
        for (w_cnt, want) in [("00", "w_cnt is 0"), ("ff", "only")] {
            let dir = tempfile::tempdir().unwrap();
            write_db(dir.path(), false);
            patch_data(dir.path(), " n 01 seat ", &format!(" n {w_cnt} seat "));
            let err = WordNet::load(dir.path()).unwrap_err().to_string();
            assert!(err.contains("data.noun:3") && err.contains(want), "{err}");
        }
    }

    #[test]
    fn crlf_database_is_a_clear_error() {
        let dir = tempfile::tempdir().unwrap();
        write_db(dir.path(), true);
        let err = WordNet::load(dir.path()).unwrap_err();
        assert!(matches!(err, KgError::Crlf { line: 1, .. }), "{err}");
        assert!(err.to_string().contains("data.noun:1"), "{err}");
    }

    #[test]
    fn shifted_offset_is_a_clear_error() {
        let dir = tempfile::tempdir().unwrap();
        write_db(dir.path(), false);
        let p = dir.path().join("data.noun");
        let text = std::fs::read_to_string(&p).unwrap().replacen("  1 This", "   1 This", 1);
        std::fs::write(&p, text).unwrap();
        let err = WordNet::load(dir.path()).unwrap_err();
        assert!(err.to_string().contains("data.noun:2") && err.to_string().contains("byte offset"), "{err}");
    }
}

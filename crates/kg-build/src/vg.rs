//! Visual Genome `relationships.json` and `objects.json` (v1.2 and v1.4,
//! docs/reference-implementations.md §6.1), read as a **stream**: the top-level array is visited
//! element by element (a serde `SeqAccess` visitor over a `BufReader`), so a ~700 MB file never
//! sits in memory; only one image record at a time does. Unknown fields (boxes,
//! `merged_object_ids`, `image_url`) are skipped without allocation.

use crate::error::{KgError, Result};
use serde::de::{DeserializeOwned, DeserializeSeed, SeqAccess, Visitor};
use serde::Deserialize;
use std::cell::Cell;
use std::io::{BufReader, Read};
use std::marker::PhantomData;
use std::path::Path;

/// A subject, object or annotated object. v1.2 has `name`; v1.4 merged objects have `names`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct VgObject {
    pub object_id: u64,
    #[serde(default)]
    pub name: Option<String>,
    #[serde(default)]
    pub names: Vec<String>,
    #[serde(default)]
    pub synsets: Vec<String>,
}

impl VgObject {
    /// All names (v1.2 `name` and/or v1.4 `names`), lower-cased and trimmed.
    pub fn all_names(&self) -> Vec<String> {
        self.name.iter().chain(self.names.iter()).map(|n| n.trim().to_lowercase()).filter(|n| !n.is_empty()).collect()
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct VgRelationship {
    #[serde(default)]
    pub relationship_id: u64,
    /// Free text, mixed case ("ON", "wears"): use [`VgRelationship::predicate_norm`].
    pub predicate: String,
    #[serde(default)]
    pub synsets: Vec<String>,
    pub subject: VgObject,
    pub object: VgObject,
}

impl VgRelationship {
    /// Lower-cased predicate with whitespace collapsed.
    pub fn predicate_norm(&self) -> String {
        self.predicate.split_whitespace().collect::<Vec<_>>().join(" ").to_lowercase()
    }
}

/// One element of `relationships.json`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct VgImageRelationships {
    #[serde(default, alias = "id")]
    pub image_id: u64,
    pub relationships: Vec<VgRelationship>,
}

/// One element of `objects.json`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct VgImageObjects {
    #[serde(default, alias = "id")]
    pub image_id: u64,
    pub objects: Vec<VgObject>,
}

struct ArraySeed<'a, T, F> {
    f: F,
    count: &'a Cell<usize>,
    _t: PhantomData<T>,
}

impl<'de, T: DeserializeOwned, F: FnMut(usize, T)> DeserializeSeed<'de> for ArraySeed<'_, T, F> {
    type Value = ();
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> std::result::Result<(), D::Error> {
        d.deserialize_seq(self)
    }
}

impl<'de, T: DeserializeOwned, F: FnMut(usize, T)> Visitor<'de> for ArraySeed<'_, T, F> {
    type Value = ();
    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a top-level JSON array of image records")
    }
    fn visit_seq<A: SeqAccess<'de>>(mut self, mut seq: A) -> std::result::Result<(), A::Error> {
        while let Some(item) = seq.next_element::<T>()? {
            let i = self.count.get();
            (self.f)(i, item);
            self.count.set(i + 1);
        }
        Ok(())
    }
}

/// Streams the elements of a top-level JSON array from `r` into `f(index, element)`; returns the
/// number of elements. A malformed record is an error with file, line, column and record index.
pub fn read_array<T: DeserializeOwned, R: Read>(r: R, path: &Path, f: impl FnMut(usize, T)) -> Result<usize> {
    let count = Cell::new(0usize);
    let mut de = serde_json::Deserializer::from_reader(BufReader::with_capacity(1 << 20, r));
    let seed = ArraySeed { f, count: &count, _t: PhantomData };
    let res = seed.deserialize(&mut de).and_then(|_| de.end());
    res.map_err(|source| KgError::Json {
        file: path.to_path_buf(),
        record: count.get(),
        line: source.line(),
        column: source.column(),
        source,
    })?;
    Ok(count.get())
}

/// Streams `relationships.json` image by image.
pub fn for_each_relationship_image(path: &Path, f: impl FnMut(usize, VgImageRelationships)) -> Result<usize> {
    let file = std::fs::File::open(path).map_err(|e| KgError::io(path, e))?;
    read_array(file, path, f)
}

/// Streams `objects.json` image by image.
pub fn for_each_object_image(path: &Path, f: impl FnMut(usize, VgImageObjects)) -> Result<usize> {
    let file = std::fs::File::open(path).map_err(|e| KgError::io(path, e))?;
    read_array(file, path, f)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Real v1.4 record of image 1 (docs/reference-implementations.md §6.1, key order as in the
    /// file).
    pub const V14: &str = r#"{"predicate": "ON", "object": {"h": 290, "object_id": 1058534, "merged_object_ids": [5046], "synsets": ["sidewalk.n.01"], "w": 722, "y": 308, "x": 78, "names": ["sidewalk"]}, "relationship_id": 15927, "synsets": ["along.r.01"], "subject": {"name": "shade", "h": 192, "synsets": ["shade.n.01"], "object_id": 5045, "w": 274, "y": 338, "x": 119}}"#;
    /// The same id in v1.2.
    pub const V12: &str = r#"{"predicate": "ON", "object": {"name": "street", "h": 262, "object_id": 5046, "synsets": ["street.n.01"], "w": 714, "y": 328, "x": 77}, "relationship_id": 15927, "synsets": ["along.r.01"], "subject": {"name": "shade", "h": 192, "object_id": 5045, "synsets": ["shade.n.01"], "w": 274, "y": 338, "x": 119}}"#;
    /// Real objects.json v1.4 element (docs/reference-implementations.md §6.1).
    pub const OBJECTS: &str = r#"[{"image_id": 1, "objects": [ {"synsets": ["tree.n.01"], "h": 557, "object_id": 1058549, "merged_object_ids": [], "names": ["trees"], "w": 799, "y": 0, "x": 0}], "image_url": "https://cs.stanford.edu/people/rak248/VG_100K_2/1.jpg"}]"#;

    #[test]
    fn real_records_v12_and_v14() {
        let text = format!(
            "[{{\"relationships\": [{V14}], \"image_id\": 1}},\n {{\"relationships\": [{V12}], \"image_id\": 1}}]"
        );
        let mut got = Vec::new();
        let n =
            read_array::<VgImageRelationships, _>(text.as_bytes(), Path::new("rel.json"), |i, img| got.push((i, img)))
                .unwrap();
        assert_eq!(n, 2);
        let r14 = &got[0].1.relationships[0];
        assert_eq!(r14.predicate_norm(), "on");
        assert_eq!(r14.object.all_names(), vec!["sidewalk"]);
        assert_eq!(r14.subject.all_names(), vec!["shade"]);
        assert_eq!(r14.synsets, vec!["along.r.01"]);
        let r12 = &got[1].1.relationships[0];
        assert_eq!(r12.object.all_names(), vec!["street"]);
        assert_eq!(r12.object.object_id, 5046);
        let mut objs = Vec::new();
        read_array::<VgImageObjects, _>(OBJECTS.as_bytes(), Path::new("objects.json"), |_, o| objs.push(o)).unwrap();
        assert_eq!(objs[0].objects[0].all_names(), vec!["trees"]);
        assert_eq!(objs[0].objects[0].synsets, vec!["tree.n.01"]);
    }

    #[test]
    fn malformed_record_names_file_line_and_record() {
        let bad = V14.replace("\"object_id\": 5045", "\"object_id\": \"x\"");
        let text = format!(
            "[{{\"relationships\": [{V12}], \"image_id\": 1}},\n{{\"relationships\": [{bad}], \"image_id\": 2}}]"
        );
        let err = read_array::<VgImageRelationships, _>(text.as_bytes(), Path::new("rel.json"), |_, _| {}).unwrap_err();
        match &err {
            KgError::Json { record, line, .. } => assert_eq!((*record, *line), (1, 2)),
            e => panic!("unexpected {e}"),
        }
        assert!(err.to_string().starts_with("rel.json:2:"), "{err}");
        let cut = &OBJECTS[..OBJECTS.len() - 5];
        assert!(read_array::<VgImageObjects, _>(cut.as_bytes(), Path::new("o.json"), |_, _| {}).is_err());
        assert!(read_array::<VgImageObjects, _>("{}".as_bytes(), Path::new("o.json"), |_, _| {}).is_err());
    }
}

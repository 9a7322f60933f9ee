//! The one check of a safetensors file's layout, run before any reader (the `safetensors` crate,
//! libtorch through tch) sees it. Those readers fail on a truncated or damaged file with a bare
//! `MetadataIncompleteBuffer` or `InvalidHeaderDeserialization`; this check names the file, the
//! byte offset, and what was expected against what was found, so the user can act on it.
//!
//! Layout (<https://github.com/huggingface/safetensors>): bytes 0..8 hold the header length `n`
//! (u64, little-endian); bytes 8..8+n a JSON object mapping each tensor name to
//! `{dtype, shape, data_offsets: [begin, end]}` (offsets relative to byte 8+n), plus an optional
//! `__metadata__` map of strings; then the data, every tensor back to back, to the end of file.

use crate::IoError;
use std::io::Read;
use std::path::{Path, PathBuf};

/// The safetensors reader's own limit on the header (100 MB); a longer one is not a header.
const MAX_HEADER: u64 = 100_000_000;

/// A safetensors file that cannot be read, with the byte offset of the problem.
#[derive(Debug, thiserror::Error)]
pub enum SafetensorsFileError {
    #[error(transparent)]
    Io(#[from] IoError),
    /// `offset` is from the start of the file; `problem` says what was expected and found.
    #[error("{}: byte {}: {problem}", file.display(), thousands(*offset))]
    Layout { file: PathBuf, offset: u64, problem: String },
}

/// `1234567` → `1,234,567`: file sizes in messages are read against `ls -l`.
fn thousands(n: u64) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

/// Checks the file at `path` reading only its header (the data section is checked against the
/// file's length), for readers that take a path (libtorch).
pub fn check_safetensors_file(path: &Path) -> Result<(), SafetensorsFileError> {
    let mut file = std::fs::File::open(path).map_err(IoError::at(path))?;
    let len = file.metadata().map_err(IoError::at(path))?.len();
    let mut prefix = [0u8; 8];
    let head_len = (len.min(8)) as usize;
    file.read_exact(&mut prefix[..head_len]).map_err(IoError::at(path))?;
    let n = header_len(path, &prefix[..head_len], len)?;
    // `n` is within the file (checked above), so this allocation is bounded by the file's size.
    let mut header = vec![0u8; n as usize];
    file.read_exact(&mut header).map_err(IoError::at(path))?;
    check_header(path, &header, len)
}

/// Checks a safetensors file already read into memory (`bytes` is the whole file at `path`).
pub fn check_safetensors(path: &Path, bytes: &[u8]) -> Result<(), SafetensorsFileError> {
    let len = bytes.len() as u64;
    let n = header_len(path, &bytes[..bytes.len().min(8)], len)?;
    check_header(path, &bytes[8..8 + n as usize], len)
}

/// Bytes 0..8: the header length, which must leave the header inside the file.
fn header_len(path: &Path, prefix: &[u8], len: u64) -> Result<u64, SafetensorsFileError> {
    let err = |offset, problem: String| SafetensorsFileError::Layout { file: path.to_path_buf(), offset, problem };
    if len < 8 {
        return Err(err(
            len,
            format!(
                "truncated: a safetensors file starts with an 8-byte header length, but the file has {len} bytes \
                 (empty or incomplete copy?)"
            ),
        ));
    }
    let n = u64::from_le_bytes(prefix.try_into().expect("8 bytes"));
    if n > MAX_HEADER {
        return Err(err(
            0,
            format!(
                "header length {} is over the format's limit of {} (not a safetensors file?)",
                thousands(n),
                thousands(MAX_HEADER)
            ),
        ));
    }
    if 8 + n > len {
        return Err(err(
            len,
            format!(
                "truncated: the header ends at byte {} but the file has {} bytes (incomplete copy, or not a \
                 safetensors file?)",
                thousands(8 + n),
                thousands(len)
            ),
        ));
    }
    Ok(n)
}

/// The element size of each safetensors dtype, in bytes.
fn dtype_size(dtype: &str) -> Option<u64> {
    Some(match dtype {
        "BOOL" | "U8" | "I8" | "F8_E5M2" | "F8_E4M3" => 1,
        "I16" | "U16" | "F16" | "BF16" => 2,
        "I32" | "U32" | "F32" => 4,
        "I64" | "U64" | "F64" => 8,
        _ => return None,
    })
}

/// The byte offset (from the start of the file) of serde_json's line:column in the header.
fn json_offset(header: &[u8], e: &serde_json::Error) -> u64 {
    let mut line = 1;
    let mut at = 0;
    for (i, &b) in header.iter().enumerate() {
        if line == e.line() {
            break;
        }
        if b == b'\n' {
            line += 1;
            at = i + 1;
        }
    }
    8 + (at + e.column().saturating_sub(1)).min(header.len()) as u64
}

struct Entry<'a> {
    name: &'a str,
    begin: u64,
    end: u64,
}

/// Bytes 8..8+n: a JSON object whose tensors fill the data section exactly, back to back.
fn check_header(path: &Path, header: &[u8], len: u64) -> Result<(), SafetensorsFileError> {
    let err = |offset, problem: String| SafetensorsFileError::Layout { file: path.to_path_buf(), offset, problem };
    let data_start = 8 + header.len() as u64;
    let value: serde_json::Value = serde_json::from_slice(header).map_err(|e| {
        let msg = e.to_string();
        // serde_json appends "at line L column C"; the byte offset replaces it.
        let msg = msg.rsplit_once(" at line ").map_or(msg.as_str(), |(m, _)| m);
        err(json_offset(header, &e), format!("the header (bytes 8..{}) is not JSON: {msg}", thousands(data_start)))
    })?;
    let serde_json::Value::Object(map) = value else {
        return Err(err(8, "the header is JSON but not an object of tensors".into()));
    };
    let mut entries = Vec::with_capacity(map.len());
    for (name, info) in &map {
        let bad = |problem: String| err(8, format!("tensor '{name}': {problem}"));
        if name == "__metadata__" {
            let strings = info.as_object().is_some_and(|m| m.values().all(serde_json::Value::is_string));
            if !strings {
                return Err(bad("expected a map of strings".into()));
            }
            continue;
        }
        let dtype = info.get("dtype").and_then(serde_json::Value::as_str);
        let size = match dtype {
            Some(d) => dtype_size(d).ok_or_else(|| bad(format!("dtype '{d}' is not a safetensors dtype")))?,
            None => return Err(bad("no 'dtype' string".into())),
        };
        let shape: Option<Vec<u64>> = info
            .get("shape")
            .and_then(serde_json::Value::as_array)
            .and_then(|dims| dims.iter().map(serde_json::Value::as_u64).collect());
        let shape = shape.ok_or_else(|| bad("'shape' is not a list of non-negative integers".into()))?;
        let offsets: Option<Vec<u64>> = info
            .get("data_offsets")
            .and_then(serde_json::Value::as_array)
            .and_then(|o| o.iter().map(serde_json::Value::as_u64).collect());
        let [begin, end] = offsets.as_deref().unwrap_or_default() else {
            return Err(bad("'data_offsets' is not a pair [begin, end] of non-negative integers".into()));
        };
        let (begin, end) = (*begin, *end);
        if end < begin {
            return Err(bad(format!("data_offsets [{begin}, {end}] end before they begin")));
        }
        let bytes = shape.iter().try_fold(size, |acc, &d| acc.checked_mul(d));
        if bytes != Some(end - begin) {
            let expected = bytes.map_or("more than 2^64".to_string(), thousands);
            return Err(bad(format!(
                "{} {shape:?} takes {expected} bytes, but data_offsets [{begin}, {end}] hold {}",
                dtype.unwrap_or_default(),
                thousands(end - begin)
            )));
        }
        entries.push(Entry { name, begin, end });
    }
    entries.sort_by_key(|e| (e.begin, e.end));
    let data_len = len - data_start;
    let mut expected = 0u64;
    let mut previous: Option<&str> = None;
    for e in &entries {
        if e.end > data_len {
            return Err(err(
                len,
                format!(
                    "truncated: tensor '{}' ends at byte {} but the file has {} bytes (incomplete copy?)",
                    e.name,
                    thousands(data_start + e.end),
                    thousands(len)
                ),
            ));
        }
        if e.begin != expected {
            let after = previous.map_or("the header".to_string(), |p| format!("tensor '{p}'"));
            return Err(err(
                data_start + e.begin,
                format!(
                    "tensor '{}' starts at byte {}, expected byte {} (right after {after}): tensors overlap or leave a gap",
                    e.name,
                    thousands(data_start + e.begin),
                    thousands(data_start + expected)
                ),
            ));
        }
        expected = e.end;
        previous = Some(e.name);
    }
    if expected != data_len {
        return Err(err(
            data_start + expected,
            format!(
                "the tensors end at byte {} but the file has {} bytes (trailing bytes: not one safetensors file?)",
                thousands(data_start + expected),
                thousands(len)
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A file of `tensors` (name, dtype, shape), with the data sections back to back.
    fn file(tensors: &[(&str, &str, &[u64])], metadata: bool) -> Vec<u8> {
        let mut header = serde_json::Map::new();
        let mut at = 0;
        for (name, dtype, shape) in tensors {
            let n = dtype_size(dtype).unwrap() * shape.iter().product::<u64>();
            header.insert(
                name.to_string(),
                serde_json::json!({"dtype": dtype, "shape": shape, "data_offsets": [at, at + n]}),
            );
            at += n;
        }
        if metadata {
            header.insert("__metadata__".into(), serde_json::json!({"format": "x"}));
        }
        let text = serde_json::to_vec(&header).unwrap();
        let mut out = (text.len() as u64).to_le_bytes().to_vec();
        out.extend(text);
        out.extend(std::iter::repeat_n(7u8, at as usize));
        out
    }

    fn message(bytes: &[u8]) -> String {
        check_safetensors(Path::new("dir/kg.safetensors"), bytes).unwrap_err().to_string()
    }

    #[test]
    fn valid_files_pass_in_memory_and_on_disk() {
        let bytes = file(&[("vg", "F32", &[3, 4]), ("ids", "I64", &[2]), ("empty", "U8", &[0])], true);
        check_safetensors(Path::new("x"), &bytes).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("w.safetensors");
        std::fs::write(&p, &bytes).unwrap();
        check_safetensors_file(&p).unwrap();
    }

    #[test]
    fn a_truncated_file_names_the_tensor_the_end_and_the_size() {
        let bytes = file(&[("a", "F32", &[2]), ("vg", "F32", &[100])], false);
        let cut = &bytes[..bytes.len() - 10];
        let e = message(cut);
        let end = bytes.len();
        assert_eq!(
            e,
            format!(
                "dir/kg.safetensors: byte {}: truncated: tensor 'vg' ends at byte {} but the file has {} bytes \
                 (incomplete copy?)",
                thousands(cut.len() as u64),
                thousands(end as u64),
                thousands(cut.len() as u64)
            )
        );
        // The file-reading check gives the same message.
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("kg.safetensors");
        std::fs::write(&p, cut).unwrap();
        let on_disk = check_safetensors_file(&p).unwrap_err().to_string();
        assert!(on_disk.ends_with(e.split_once(": ").unwrap().1), "{on_disk}");
    }

    #[test]
    fn a_cut_inside_the_header_or_the_length_says_so() {
        let bytes = file(&[("a", "F32", &[2])], false);
        assert!(message(&bytes[..5]).contains("byte 5: truncated: a safetensors file starts with an 8-byte"));
        assert!(message(&bytes[..20]).contains("byte 20: truncated: the header ends at byte"));
        assert!(message(b"").contains("the file has 0 bytes"));
    }

    #[test]
    fn a_text_file_is_not_a_safetensors_file() {
        let e = message(b"not a safetensors file at all, just text");
        assert!(e.contains("byte 0: header length") && e.contains("not a safetensors file?"), "{e}");
    }

    #[test]
    fn a_header_that_is_not_json_names_the_byte() {
        let mut bytes = file(&[("a", "F32", &[2])], false);
        // `{"a":` becomes `{"a"#`: serde_json stops at the fifth header byte.
        bytes[8 + 4] = b'#';
        let e = message(&bytes);
        assert!(e.contains("byte 12: the header (bytes 8..") && e.contains("is not JSON: expected `:`"), "{e}");
        assert!(!e.contains("line 1"), "{e}");
    }

    #[test]
    fn inconsistent_entries_are_named() {
        let with = |entry: serde_json::Value| {
            let text = serde_json::to_vec(&serde_json::json!({ "t": entry })).unwrap();
            let mut out = (text.len() as u64).to_le_bytes().to_vec();
            out.extend(text);
            out.extend([0u8; 8]);
            message(&out)
        };
        let e = with(serde_json::json!({"dtype": "F32", "shape": [3], "data_offsets": [0, 8]}));
        assert!(e.contains("tensor 't': F32 [3] takes 12 bytes, but data_offsets [0, 8] hold 8"), "{e}");
        let e = with(serde_json::json!({"dtype": "Q7", "shape": [2], "data_offsets": [0, 8]}));
        assert!(e.contains("dtype 'Q7' is not a safetensors dtype"), "{e}");
        let e = with(serde_json::json!({"dtype": "F32", "shape": [-2], "data_offsets": [0, 8]}));
        assert!(e.contains("'shape' is not a list"), "{e}");
        let e = with(serde_json::json!({"dtype": "F32", "shape": [2], "data_offsets": [8]}));
        assert!(e.contains("'data_offsets' is not a pair"), "{e}");
        let e = with(serde_json::json!({"dtype": "U8", "shape": [4], "data_offsets": [4, 8]}));
        assert!(e.contains("starts at byte") && e.contains("right after the header"), "{e}");
        let e = with(serde_json::json!({"dtype": "U8", "shape": [4], "data_offsets": [0, 4]}));
        assert!(e.contains("trailing bytes"), "{e}");
        let e = with(
            serde_json::json!({"dtype": "U8", "shape": [4294967296u64, 4294967296u64, 2], "data_offsets": [0, 8]}),
        );
        assert!(e.contains("more than 2^64"), "{e}");
    }

    #[test]
    fn what_the_check_accepts_the_safetensors_reader_reads() {
        let bytes = file(&[("a", "F32", &[2, 2]), ("b", "BF16", &[3])], true);
        check_safetensors(Path::new("x"), &bytes).unwrap();
        assert!(safetensors::SafeTensors::deserialize(&bytes).is_ok());
    }

    #[test]
    fn numbers_get_thousands_separators() {
        assert_eq!(thousands(0), "0");
        assert_eq!(thousands(999), "999");
        assert_eq!(thousands(1000), "1,000");
        assert_eq!(thousands(41_232), "41,232");
        assert_eq!(thousands(1_234_567), "1,234,567");
    }
}

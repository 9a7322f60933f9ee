#!/usr/bin/env python3
"""Regenerates the bad-input corpus (one file per failure case). Run from the repo root:
`python3 tests/bad-inputs/make_corpus.py`. The files are committed; this script only documents
how each was made (binary and gzip cases cannot be written by hand)."""
import gzip, os, struct

ROOT = os.path.dirname(os.path.abspath(__file__))

def w(rel, data):
    p = os.path.join(ROOT, rel)
    os.makedirs(os.path.dirname(p), exist_ok=True)
    with open(p, "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())

# A valid scan has two instances (1 = floor, 2 = chair) far enough apart to be separate objects
# and close enough to be a candidate edge; each bad case breaks exactly one thing.
def verts():
    out = []
    for i in range(12):
        out.append((0.1 * (i % 4), 0.1 * (i // 4), 0.0, 1))
    for i in range(12):
        out.append((0.1 * (i % 4), 0.1 * (i // 4), 0.3, 2))
    return out

HDR = "ply\nformat {fmt} 1.0\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\nproperty ushort objectId\nend_header\n"

def ascii_ply(vs, n=None, hdr=HDR):
    body = "".join(f"{x} {y} {z} {o}\n" for x, y, z, o in vs)
    return hdr.format(fmt="ascii", n=len(vs) if n is None else n) + body

def binary_ply(vs):
    body = b"".join(struct.pack("<fffH", *v) for v in vs)
    return HDR.format(fmt="binary_little_endian", n=len(vs)).encode() + body

v = verts()
w("ply/count-too-large.ply", ascii_ply(v, n=40))
w("ply/count-too-small.ply", ascii_ply(v, n=20))
w("ply/count-huge.ply", ascii_ply(v, n=18446744073709551615))
w("ply/unknown-property-type.ply", ascii_ply(v).replace("property ushort objectId", "property float128 objectId"))
w("ply/missing-property-z.ply", "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty ushort objectId\nend_header\n0 0 1\n1 1 2\n")
w("ply/missing-instance-property.ply", "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n1 1 1\n")
w("ply/truncated-binary.ply", binary_ply(v)[:-7])
w("ply/non-numeric-ascii.ply", ascii_ply(v).replace("0.1 0.0 0.3 2", "0.1 abc 0.3 2", 1))
w("ply/zero-vertices.ply", ascii_ply([]))
w("ply/not-a-ply.ply", "solid cube\nfacet normal 0 0 1\n")
w("ply/instance-not-integer.ply", ascii_ply(v).replace("property ushort objectId", "property float objectId").replace(" 0.3 2\n", " 0.3 2.5\n", 1))
# Tolerated: NaN / Inf vertices are dropped and counted (reader docs); the scan is still used.
nan = list(v)
nan[0] = (float("nan"), 0.0, 0.0, 1)
nan[13] = (0.0, float("inf"), 0.3, 2)
w("ply/nan-inf-coordinates.ply", ascii_ply(nan))

# semseg.v2.json of the scan
good_groups = '[{"id": 0, "objectId": 1, "label": "floor", "segments": []}, {"id": 1, "objectId": 2, "label": "chair", "segments": []}]'
w("semseg/malformed.json", '{"scan_id": "scan0", "segGroups": [{"id": 0, "objectId": 1, "label": "floor"},\n')
w("semseg/wrong-type.json", '{"scan_id": "scan0",\n "segGroups": [{"id": 0, "objectId": "one", "label": "floor"}]}')
w("semseg/missing-key.json", '{"scan_id": "scan0",\n "groups": ' + good_groups + '}')
w("semseg/duplicate-object-id.json", '{"scan_id": "scan0", "segGroups": [\n {"id": 0, "objectId": 1, "label": "floor"},\n {"id": 1, "objectId": 2, "label": "chair"},\n {"id": 2, "objectId": 2, "label": "table"}]}')

# relationships.json at the dataset root (predicate 1 = "supported by", 14 = "standing on" in 3DSSG)
w("relationships/malformed.json", '{"scans": [{"scan": "scan0", "relationships": [[2, 1, 1, "supported by"]\n')
w("relationships/wrong-type.json", '{"scans": [{"scan": "scan0",\n "relationships": [[2, 1, "one", "supported by"]]}]}')
w("relationships/missing-key.json", '{"scans": [{"scan": "scan0",\n "rels": [[2, 1, 1, "supported by"]]}]}')
w("relationships/duplicate-scan.json", '{"scans": [{"scan": "scan0", "relationships": [[2, 1, 1, "supported by"]]},\n {"scan": "scan0", "relationships": [[2, 1, 1, "supported by"]]}]}')
# Tolerated (counted skips, prep summary): real 3DSSG tuples name objects outside a setting.
w("relationships/missing-object.json", '{"scans": [{"scan": "scan0", "relationships": [[2, 1, 1, "supported by"], [99, 1, 1, "supported by"]]}]}')
w("relationships/predicate-id-name-mismatch.json", '{"scans": [{"scan": "scan0", "relationships": [[2, 1, 1, "supported by"], [2, 1, 14, "supported by"]]}]}')
# Defects named by position under `prep --strict` (each a counted drop without it).
w("relationships/predicate-id-out-of-range.json", '{"scans": [{"scan": "scan0", "relationships": [[2, 1, 1, "supported by"], [2, 1, 99, "floating"]]}]}')
w("relationships/self-relationship.json", '{"scans": [{"scan": "scan0", "relationships": [[2, 1, 1, "supported by"], [2, 2, 1, "supported by"]]}]}')

# Split files (replace the one-scan dataset's train_scans.txt; see README)
w("splits/listed-in-two-splits/train_scans.txt", "scan0\n")
w("splits/listed-in-two-splits/validation_scans.txt", "scan0\n")
w("splits/missing-scan/train_scans.txt", "scan0\nscan9\n")
w("splits/empty-test-split/test_scans.txt", "")
w("splits/3rscan-listed-twice/3RScan.json", '[{"reference": "scan0", "type": "train", "scans": []},\n {"reference": "r1", "type": "test", "scans": [{"reference": "scan0"}]}]')

# 3DSSG objects.json (read by ksgn_pointcloud::readers::read_objects)
w("objects/malformed.json", '{"scans": [{"scan": "scan0", "objects": [{"id": "1", "global_id": "6", "label": "floor"}\n')
w("objects/wrong-type.json", '{"scans": [{"scan": "scan0",\n "objects": [{"id": 1, "global_id": "6", "label": "floor"}]}]}')
w("objects/missing-key.json", '{"scans": [{"scan": "scan0",\n "objects": [{"id": "1", "global_id": "6"}]}]}')
w("objects/duplicate-id.json", '{"scans": [{"scan": "scan0", "objects": [\n {"id": "1", "global_id": "6", "label": "floor"},\n {"id": "1", "global_id": "5", "label": "chair"}]}]}')

# Visual Genome relationships.json (--vg-relationships)
rel = '{"relationship_id": 1, "predicate": "ON", "subject": {"object_id": 1, "name": "chair"}, "object": {"object_id": 2, "name": "floor"}}'
w("vg/malformed.json", '[{"image_id": 1, "relationships": [' + rel + ',\n')
w("vg/wrong-type.json", '[{"image_id": 1, "relationships": [' + rel + ']},\n {"image_id": 2, "relationships": [' + rel.replace('"object_id": 2', '"object_id": "two"') + ']}]')
w("vg/missing-key.json", '[{"image_id": 1, "relationships": [' + rel + ']},\n {"image_id": 2, "relationships": [' + rel.replace('"predicate": "ON", ', '') + ']}]')
w("vg/not-an-array.json", '{"image_id": 1, "relationships": []}')

# ConceptNet 5.7 assertions (--conceptnet)
good = "/a/[/r/RelatedTo/,/c/en/chair/,/c/en/table/]\t/r/RelatedTo\t/c/en/chair\t/c/en/table\t{\"weight\": 1.0}\n"
w("conceptnet/wrong-column-count.csv", "/a/[/r/RelatedTo/,/c/en/chair/,/c/en/table/]\t/r/RelatedTo\t/c/en/chair\n" * 3)
w("conceptnet/bad-gzip.csv.gz", b"\x1f\x8b\x08\x00" + b"this is not deflate data" * 4)
w("conceptnet/truncated-gzip.csv.gz", gzip.compress((good * 2000).encode(), mtime=0)[:300])

# WordNet dict directories (--wordnet DIR): a CRLF copy of a tiny database, and one missing files
data_noun = "00000000 03 n 01 entity 0 000 | that which is perceived\n"
index_noun = "entity n 1 0 0 1 0 00000000\n"
w("wordnet/crlf/data.noun", data_noun.replace("\n", "\r\n"))
w("wordnet/crlf/index.noun", index_noun.replace("\n", "\r\n"))
w("wordnet/crlf/data.verb", "")
w("wordnet/crlf/index.verb", "")
w("wordnet/missing-files/README", "a WordNet dict directory without data.noun / index.noun\n")
w("wordnet/missing-index/data.noun", data_noun)

# GloVe text (--glove)
w("glove/ragged-rows.txt", "chair 0.1 0.2 0.3\ntable 0.1 0.2\nfloor 0.1 0.2 0.3\n")
w("glove/non-numeric.txt", "chair 0.1 0.2 0.3\ntable 0.1 x 0.3\n")
w("glove/empty.txt", "")

# Training configs (--config)
w("config/unknown-key.toml", "[optim]\niterations = 10\nlearning_rate = 0.001\nlambda_obj = 0.5\nmomentum = 0.9\n")
w("config/wrong-type.toml", "[optim]\niterations = \"many\"\nlearning_rate = 0.001\nlambda_obj = 0.5\n")
w("config/malformed.toml", "[optim\niterations = 10\n")

# Scene statistics (ksgn synth --stats)
w("stats/malformed.json", '{"version": 1,\n "n_scans": ')
w("stats/wrong-type.json", '{"version": "one"}')

# Checkpoint files (replace the file of a fresh run's current checkpoint; see README)
w("checkpoint/state-truncated.json", '{"iteration": 10, "adam_step": 10, "metrics_rows"')
w("checkpoint/weights-truncated.safetensors", struct.pack("<Q", 120) + b'{"x":{"dtype":"F32","shape":[4,4],"data_offsets":[0,64]}}' + b" " * 62 + b"\x00" * 10)
w("checkpoint/pointer-dangling.json", '{"dir": "last-000000010-0"}')
w("checkpoint/meta-truncated.json", '{"run": {"model": "sgpn", "setting": "o160r26", "label_set": "')
# A checkpoint of another setting: the test's run is SGPN O160R26.
w("checkpoint/meta-other-setting.json", '{"run": {"model": "sgpn", "setting": "o27r7", "label_set": "0", "knowledge_graph": null}, "shapes": {}}')

def safetensors(tensors, meta=None):
    """A safetensors file of F32 tensors (name, shape), data back to back."""
    import json
    h, at = {}, 0
    for name, shape in tensors:
        n = 4
        for d in shape:
            n *= d
        h[name] = {"dtype": "F32", "shape": shape, "data_offsets": [at, at + n]}
        at += n
    if meta:
        h["__metadata__"] = meta
    t = json.dumps(h, sort_keys=True).encode()
    t += b" " * (-len(t) % 8)
    return struct.pack("<Q", len(t)) + t + bytes(at)

opt = safetensors([("m.w", [8, 8]), ("v.w", [8, 8])])
w("checkpoint/optimizer-truncated.safetensors", opt[: len(opt) - 100])
# A knowledge graph cut short (an interrupted copy): the last tensor ends past the end of file.
kg = safetensors(
    [("obj_obj", [2, 4, 4]), ("obj_pred", [2, 4, 3]), ("pred_obj", [2, 3, 4]), ("pred_pred", [1, 3, 3]),
     ("obj_embedding", [4, 8]), ("pred_embedding", [3, 8])],
    {"format": "ksgn-kg", "setting": "o160r26"},
)
w("kg/truncated.safetensors", kg[: len(kg) * 2 // 3])

# Prep cache samples files (replace train.samples of a fresh cache): a copy cut inside the first
# sample's object points, and a file that is not a samples file.
def samples():
    b = b"KSGNSMP1" + struct.pack("<I", 2) + struct.pack("<Q", 1)
    b += struct.pack("<Q", 5) + b"scan0" + struct.pack("<4Q", 3, 32, 32, 26)
    b += struct.pack("<Q", 2) + struct.pack("<2I", 1, 2)
    b += struct.pack("<Q", 2 * 32 * 3) + bytes(4 * 2 * 32 * 3)
    return b
w("cache/train-truncated.samples", samples()[:200])
w("cache/not-a-samples-file.samples", "manifest: this is not a samples file\n")

# Found by fuzzing (fuzz target `wordnet`): a synset that is its own hypernym. WordNet::load must
# reject the cycle; accepted, max_depth / min_depth recurse until the stack overflows.
l1 = "00000000 03 n 01 entity 0 001 ~ 00000074 n 0000 | that which is perceived\n"
l2 = "00000074 03 n 01 object 0 001 @ 00000074 n 0000 | a tangible thing\n"
assert len(l1) == 74
w("wordnet/hypernym-cycle/data.noun", l1 + l2)
w("wordnet/hypernym-cycle/index.noun", "entity n 1 1 ~ 1 0 00000000\nobject n 1 1 @ 1 0 00000074\n")
w("wordnet/hypernym-cycle/data.verb", "")
w("wordnet/hypernym-cycle/index.verb", "")

# Found by fuzzing: a synset line with w_cnt 0 (no lemma; WordNet::name indexes words[0]) and a
# w_cnt of 2^48-1 (the word list is allocated with that capacity before the line is checked).
w("wordnet/no-lemma/data.noun", "00000000 y0 n 0000 0 03 n n01 entity \n")
w("wordnet/no-lemma/index.noun", "")
w("wordnet/no-lemma/data.verb", "")
w("wordnet/no-lemma/index.verb", "")
w("wordnet/word-count-huge/data.noun", "00000000 03 n ffffffffffff entity 0 000 | x\n")
w("wordnet/word-count-huge/index.noun", "")
w("wordnet/word-count-huge/data.verb", "")
w("wordnet/word-count-huge/index.verb", "")

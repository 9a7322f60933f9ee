#!/bin/sh
# Writes the seed inputs of every fuzz target into fuzz/corpus/<target>/: small valid inputs
# plus the matching cases of tests/bad-inputs/ (58 files). The corpus is not committed: run this
# once before fuzzing; libFuzzer then grows corpus/ in place. Rerunning it (e.g. after
# `cargo fuzz cmin`, which renames seeds to hashes) puts the named seeds back.
set -e
cd "$(dirname "$0")"
B=../tests/bad-inputs
mkdir -p corpus/ply corpus/sssg_json corpus/vg corpus/conceptnet corpus/wordnet corpus/glove corpus/safetensors_header
cp $B/ply/*.ply corpus/ply/
python3 - <<'EOF'
import struct
v=[(0.1*(i%4),0.1*(i//4),z,o) for z,o in [(0.0,1),(0.3,2)] for i in range(6)]
h="ply\nformat {f} 1.0\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nproperty ushort objectId\nproperty uint globalId\nproperty uchar NYU40\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
a=h.format(f="ascii",n=len(v))+"".join(f"{x} {y} {z} 10 20 30 {o} {o} 5\n" for x,y,z,o in v)+"3 0 1 2\n"
open("corpus/ply/good-ascii.ply","w").write(a)
for f,e in [("binary_little_endian","<"),("binary_big_endian",">")]:
    b=h.format(f=f,n=len(v)).encode()+b"".join(struct.pack(e+"fffBBBHIB",x,y,z,10,20,30,o,o,5) for x,y,z,o in v)+struct.pack(e+"Biii",3,0,1,2)
    open(f"corpus/ply/good-{f}.ply","wb").write(b)
# wordnet seeds: data.noun 0xFF index.noun (offsets are byte offsets of the lines)
l1 = "00000000 03 n 01 entity 0 001 ~ 00000050 n 0000 | that which is perceived\n"
off2 = len(l1.encode())
l1 = l1.replace("00000050", f"{off2:08d}")
l2 = f"{off2:08d} 03 n 01 object 0 001 @ 00000000 n 0000 | a tangible thing\n"
data = l1 + l2
index = "entity n 1 1 ~ 1 0 00000000\nobject n 1 1 @ 1 0 %08d\n" % off2
open("corpus/wordnet/good", "wb").write(data.encode() + b"\xff" + index.encode())
open("corpus/wordnet/crlf", "wb").write(data.replace("\n", "\r\n").encode() + b"\xff" + index.encode())
open("corpus/wordnet/missing-index", "wb").write(data.encode())
EOF
cp $B/semseg/*.json corpus/sssg_json/
for f in $B/relationships/*.json $B/objects/*.json; do cp $f corpus/sssg_json/$(basename $(dirname $f))-$(basename $f); done
cat > corpus/sssg_json/good-semseg.json <<'EOF'
{"scan_id": "scan0", "segGroups": [{"id": 0, "objectId": 1, "label": "floor", "segments": [1, 2], "obb": {"centroid": [0, 0, 0], "axesLengths": [1, 1, 1], "normalizedAxes": [1, 0, 0, 0, 1, 0, 0, 0, 1]}}]}
EOF
cat > corpus/sssg_json/good-objects.json <<'EOF'
{"scans": [{"scan": "s", "objects": [{"id": "1", "global_id": "6", "label": "floor", "ply_color": "#aec7e8", "attributes": {"color": ["grey"]}, "affordances": ["walking on"]}]}]}
EOF
cat > corpus/sssg_json/good-relationships.json <<'EOF'
{"scans": [{"scan": "s", "split": 1, "objects": {"1": "floor", "2": "chair"}, "relationships": [[2, 1, 1, "supported by"], [1, 2, 0, "none"]]}]}
EOF
cat > corpus/sssg_json/good-3rscan.json <<'EOF'
[{"reference": "r1", "type": "train", "ambiguity": [], "scans": [{"reference": "s1", "transform": [1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1]}]}, {"reference": "r2", "type": "validation", "scans": []}]
EOF
cp $B/vg/*.json corpus/vg/
cat > corpus/vg/good-v14.json <<'EOF'
[{"image_id": 1, "relationships": [{"predicate": "ON", "object": {"h": 290, "object_id": 1058534, "merged_object_ids": [5046], "synsets": ["sidewalk.n.01"], "w": 722, "y": 308, "x": 78, "names": ["sidewalk"]}, "relationship_id": 15927, "synsets": ["along.r.01"], "subject": {"name": "shade", "h": 192, "synsets": ["shade.n.01"], "object_id": 5045, "w": 274, "y": 338, "x": 119}}]}]
EOF
cat > corpus/vg/good-objects.json <<'EOF'
[{"id": 1, "objects": [{"object_id": 1, "names": ["chair"], "synsets": ["chair.n.01"]}, {"object_id": 2, "name": "Table "}]}]
EOF
cp $B/conceptnet/* corpus/conceptnet/
printf '/a/[/r/RelatedTo/,/c/en/chair/n/,/c/en/table/]\t/r/RelatedTo\t/c/en/chair/n\t/c/en/table\t{"dataset": "/d/conceptnet/4/en", "weight": 1.0}\n/a/[/r/IsA/,/c/fr/chaise/,/c/fr/meuble/]\t/r/IsA\t/c/fr/chaise\t/c/fr/meuble\t{"weight": 2.0}\n' > corpus/conceptnet/good.csv
gzip -n -c corpus/conceptnet/good.csv > corpus/conceptnet/good.csv.gz
cp $B/glove/*.txt corpus/glove/
printf 'chair 0.1 0.2 0.3\ntable -0.5 1e-3 2\nkitchen 0 0 1\ncabinet 1 1 1\n' > corpus/glove/good.txt
cp $B/checkpoint/*.safetensors $B/kg/*.safetensors corpus/safetensors_header/
python3 - <<'EOF'
import json, struct
def st(tensors, meta=None):
    h, at = {}, 0
    for name, dtype, shape, size in tensors:
        n = size
        for d in shape: n *= d
        h[name] = {"dtype": dtype, "shape": shape, "data_offsets": [at, at + n]}
        at += n
    if meta: h["__metadata__"] = meta
    t = json.dumps(h).encode(); t += b" " * (-len(t) % 8)
    return struct.pack("<Q", len(t)) + t + bytes(i % 251 for i in range(at))
open("corpus/safetensors_header/good", "wb").write(st([("a", "F32", [2, 3], 4), ("b", "I64", [2], 8), ("e", "U8", [0], 1)], {"format": "x"}))
open("corpus/safetensors_header/good-bf16", "wb").write(st([("w", "BF16", [4], 2)]))
EOF

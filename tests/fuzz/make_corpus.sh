#!/usr/bin/env bash
# Writes the seed inputs of tests/fuzz/corpus/<target>/seed-* (committed; scripts/fuzz.sh
# adds the inputs that reached new code beside them). Text formats and NumPy/pickle bytes
# are written here; the checkpoint and packed HDF5 seeds by the project's own writers,
# through their fuzz targets (MS_FUZZ_WRITE_SEED), so they are exactly what it writes.
set -euo pipefail
cd "$(dirname "$0")/../.."
c=tests/fuzz/corpus
mkdir -p $c/{npy,caption_line,babel_json,config,prompts,bvh,pickle,packed,checkpoint}
python3 - "$c" <<'PY'
import json, pickle, struct, sys
c = sys.argv[1]
def npy(descr, shape, payload, version=1, fortran=False):
    header = "{'descr': '%s', 'fortran_order': %s, 'shape': %s, }" % (descr, fortran, repr(tuple(shape)))
    size_bytes = 2 if version == 1 else 4
    pad = 64 - (10 + (size_bytes - 2) + len(header) + 1) % 64
    header += " " * pad + "\n"
    length = struct.pack("<H" if version == 1 else "<I", len(header))
    return b"\x93NUMPY" + bytes([version, 0]) + length + header.encode("latin1") + payload
floats = struct.pack("<6f", *[0.5 * i for i in range(6)])
open(f"{c}/npy/seed-float32", "wb").write(npy("<f4", (2, 3), floats))
open(f"{c}/npy/seed-int64-fortran", "wb").write(npy("<i8", (3, 2), struct.pack("<6q", *range(6)), fortran=True))
open(f"{c}/npy/seed-float64-v2", "wb").write(npy("<f8", (4,), struct.pack("<4d", 1, 2, 3, 4), version=2))
open(f"{c}/npy/seed-unicode", "wb").write(npy("<U4", (), "male".encode("utf-32-le")))
open(f"{c}/caption_line/seed", "w").write(
    "a man kicks with his left leg.#a/DET man/NOUN kick/VERB with/ADP his/DET left/ADJ leg/NOUN#0.0#0.0\n"
    "then he turns around#then/ADV he/PRON turn/VERB around/ADV#1.5#3.25\n"
    "a person waves#a/DET person/NOUN wave/VERB#nan#nan\n")
babel = {"1": {"babel_sid": 1, "url": "https://example/1", "feat_p": "CMU/CMU/01/01_01_poses.npz", "dur": 3.0,
               "seq_ann": {"labels": [{"raw_label": "walk", "proc_label": "walk", "seg_id": "a", "act_cat": ["walk"]}]},
               "frame_ann": {"labels": [
                   {"raw_label": "walk", "proc_label": "walk", "seg_id": "b", "act_cat": ["walk"], "start_t": 0.0, "end_t": 1.5},
                   {"raw_label": "transition", "proc_label": "transition", "seg_id": "c", "act_cat": ["transition"], "start_t": 1.5, "end_t": 1.8},
                   {"raw_label": "sit down", "proc_label": "sit down", "seg_id": "d", "act_cat": ["sit"], "start_t": 1.8, "end_t": 3.0}]}},
         "2": {"babel_sid": 2, "url": "https://example/2", "feat_p": "KIT/KIT/3/walk_01_poses.npz", "dur": 2.0,
               "seq_ann": {"labels": [{"raw_label": "jump", "proc_label": "jump", "seg_id": "e", "act_cat": ["jump"]}]},
               "frame_ann": None}}
open(f"{c}/babel_json/seed", "w").write(json.dumps(babel))
open(f"{c}/config/seed", "w").write(
    "seed: 3\ndata:\n  fps: 20\ntrain:\n  mask:\n    steps: 4\n    batch_size: 8\n---\ntrain.tokenizer.steps=2\nprecision=bfloat16\n")
open(f"{c}/prompts/seed", "w").write("a person walks forward | 3\n# a comment\n\nthen waves both hands\nsits down |2.5\n")
open(f"{c}/bvh/seed", "w").write(
    "HIERARCHY\nROOT pelvis\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n"
    "  JOINT spine\n  {\n    OFFSET 0 10 0\n    CHANNELS 3 Zrotation Yrotation Xrotation\n"
    "    End Site\n    {\n      OFFSET 0 5 0\n    }\n  }\n}\nMOTION\nFrames: 2\nFrame Time: 0.05\n"
    "0 90 0 0 0 0 0 0 0\n1 90 0 10 20 30 5 0 0\n")
# First byte: even = a plain-data pickle, odd = a torch.save data.pkl.
open(f"{c}/pickle/seed-vocabulary", "wb").write(b"\0" + pickle.dumps({"walk": 0, "wave": 1, "sit": 2}, protocol=2))
open(f"{c}/pickle/seed-words", "wb").write(b"\2" + pickle.dumps(["walk", "wave", 3.5, None, True, (1, b"x")], protocol=4))
PY
# torch.save data.pkl files: those of the small evaluator (finest.tar) and CLIP fixtures.
python3 - "$c" tests/fixtures/t2m_finest_small.tar tests/fixtures/clip_text_small.pt <<'PY'
import sys, zipfile
c = sys.argv[1]
for archive in sys.argv[2:]:
    z = zipfile.ZipFile(archive)
    pkl = next(n for n in z.namelist() if n.endswith("/data.pkl"))
    open(f"{c}/pickle/seed-torch-{pkl.split('/')[0]}", "wb").write(b"\1" + z.read(pkl))
PY
MS_FUZZ_WRITE_SEED=$c/packed/seed build-sanitize/fuzz_packed
MS_FUZZ_WRITE_SEED=$c/checkpoint/seed build-sanitize/fuzz_checkpoint
ls -l $c/*

# MotionStream on HumanML3D, the paper's configuration. The built-in
# defaults are these values; the file names them so a sweep can override each one.
run_dir: runs/humanml3d/paper
device: auto
threads: 1
seed: 1234

data:
  root: data/HumanML3D            # the official folder, or its `motionstream data pack` file
  min_frames: 40
  max_frames: 196
  fps: 20.0
  on_bad_clip: fail

text:                             # frozen CLIP ViT-B/32 text tower; its features are cached once
  encoder: clip
  clip_weights: models/clip/ViT-B-32.pt
  merges: models/clip/bpe_simple_vocab_16e6.txt.gz
  cache: true

train:
  tokenizer: {steps: 200000, batch_size: 256, lr: 2.0e-4, checkpoint_every: 5000}
  mask: {steps: 150000, batch_size: 64, lr: 2.0e-4, checkpoint_every: 5000}
  residual: {steps: 150000, batch_size: 64, lr: 2.0e-4, checkpoint_every: 5000}
  length: {steps: 20000, batch_size: 64, lr: 1.0e-3, checkpoint_every: 5000}
  evaluator: {steps: 100000, batch_size: 32, lr: 1.0e-4, checkpoint_every: 5000}

# MotionStream on HumanML3D, the paper's configuration. The built-in defaults are these
# values (each written once, in the *_options.h beside its code); this file names them,
# with their source, so a sweep can override each one. "Paper" is the MotionStream paper
# (§ numbers); where it is silent the value follows MoMask's code (options/vq_option.py,
# options/train_option.py, models/), which the paper builds on. Epochs are steps of
# HumanML3D's training split: 23,384 motions (train.txt) are 92 batches of 256.
run_dir: runs/humanml3d/paper
device: auto
threads: 1
seed: 1234

data:
  root: data/HumanML3D            # the official folder, or its `motionstream data pack` file
  min_frames: 40                  # paper §4.1.3: subsequences of 40 to 196 frames
  max_frames: 196
  fps: 20.0
  on_bad_clip: fail
  feat_bias: 5.0                  # MoMask's RVQ-VAE: root and foot-contact std divided by 5 (vq_option.py)

tokenizer:                        # paper §4.1.3: 6 quantisers of 1,024 codes of dimension 8
  num_quantizers: 6
  codebook_size: 1024
  code_dim: 8
  width: 512                      # MoMask's RVQ-VAE: width 512, dilation growth 3, down_t 2, stride 2
  depth: 3                        # paper §4.1.3: 3 layers of ResNet blocks
  dilation_growth: 3
  down_t: 2
  stride: 2
  dropout: 0.2                    # MoMask's ResConv1DBlock (models/vq/resnet.py)
  quantizer_dropout_prob: 0.2     # MoMask's quantize_dropout_prob (the paper's "quantization layer dropout", §3.1)
  commitment_weight: 0.02         # MoMask's commit
  code_mask_fraction: 0.2         # paper §3.1 code masking; the paper gives no fraction: this framework's choice (docs/method.md)

text:                             # paper §4.1.3: CLIP ViT-B/32, frozen as in MoMask; its features are cached once
  encoder: clip
  clip_weights: models/clip/ViT-B-32.pt
  merges: models/clip/bpe_simple_vocab_16e6.txt.gz
  cache: true

mask:                             # paper §4.1.3: 6 blocks, 6 heads, width 384, self- then cross-attention
  width: 384
  layers: 6
  heads: 6
  ffn_width: 1024                 # MoMask's ff_size
  dropout: 0.2                    # MoMask's dropout (base_option.py)
  condition: cross_attention      # paper §3.2 condition injection
  compression: 2                  # paper §3.2 token compression before the mask transformer; R = 2 (Table 4)
  condition_drop: 0.1             # MoMask's cond_drop_prob for the mask transformer
residual:                         # paper §3.3: the same blocks; no compression (the paper describes it for the mask transformer only)
  width: 384
  layers: 6
  heads: 6
  ffn_width: 1024
  dropout: 0.2
  condition: cross_attention
  compression: 1
  condition_drop: 0.2             # MoMask's README: the residual transformer with --cond_drop_prob 0.2
length:
  hidden: 512                     # MoMask's LengthEstimator: 512 -> 256 -> 128 -> 50 classes (models/vq/model.py)

eval:                             # T2M / MoMask's text-to-motion protocol; FlowMDM's composition protocol
  repeats: 20
  batch_size: 32
  diversity_pairs: 300
  mm_samples: 100
  mm_repeats: 30
  mm_pairs: 10
  composition_repeats: 10
  composition_data: humanml3d
  transition_window: 60           # paper §4.1.3: L_tr = 60 frames for HumanML3D
  reference_min_frames: 70        # FlowMDM's real HumanML3D subsequences: 70 <= T < 200 (runners/eval.py)
  reference_max_frames: 199
  gt_jerk: 0.033031363            # FlowMDM's HumanML3D ground-truth jerk (utils/metrics.py), for comparable AUJ

train:                            # paper §4.1.3: AdamW, lr 2e-4, batch 256 for the tokenizer and both transformers
  tokenizer: {steps: 138000, batch_size: 256, lr: 2.0e-4, checkpoint_every: 5000,   # 1,500 epochs
              warmup_steps: 2000, lr_milestones: [150000, 250000], lr_gamma: 0.1}    # MoMask's VQ schedule
  mask: {steps: 13800, batch_size: 256, lr: 2.0e-4, checkpoint_every: 2000,         # 150 epochs
         warmup_steps: 2000, lr_milestones: [50000], weight_decay: 1.0e-5}          # MoMask's transformer schedule
  residual: {steps: 18400, batch_size: 256, lr: 2.0e-4, checkpoint_every: 2000,     # 200 epochs
             warmup_steps: 2000, lr_milestones: [50000], weight_decay: 1.0e-5}
  length: {steps: 109800, batch_size: 64, lr: 1.0e-4, checkpoint_every: 5000}       # MoMask's TrainLenEstOptions: 300 epochs
  evaluator: {steps: 100000, batch_size: 32, lr: 1.0e-4, checkpoint_every: 5000}    # only for data without the official evaluator

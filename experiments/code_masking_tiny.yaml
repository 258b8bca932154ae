# The code masking fraction (paper §3.1 code masking; the paper gives no fraction), at
# tiny scale on the synthetic data with 3 seeds: 0 (none), 0.05, 0.1, 0.2 (the full
# model) and 0.4. At this scale code masking trades the clips' quality (FID, R-precision)
# against the smoothness of the joins (Peak Jerk, AUJ); the figures plot one against the
# other. The default fraction is chosen by the rule docs/method.md states ("Code
# masking"). Shares the tiny Tables' run root: full and no_code_masking are Table 3's.
# The committed report (experiments/results/code_masking_tiny.md) ran when the default was
# 0.1: its `full` row is 0.1 and its `code_mask_0.2` row today's default.
data: {clips: 1600, sequences: 60}
run_root: runs/sweeps/humanml3d_tiny
seeds: [1234, 7, 11]
protocols: [t2m, composition]
variants:
  - name: full   # code_mask_fraction 0.2, the default
  - name: no_code_masking
    set: {tokenizer.code_mask_fraction: 0}
    train: [tokenizer, mask, residual, length]
  - name: code_mask_0.05
    set: {tokenizer.code_mask_fraction: 0.05}
    train: [tokenizer, mask, residual, length]
  - name: code_mask_0.1
    set: {tokenizer.code_mask_fraction: 0.1}
    train: [tokenizer, mask, residual, length]
  - name: code_mask_0.4
    set: {tokenizer.code_mask_fraction: 0.4}
    train: [tokenizer, mask, residual, length]
report:
  t2m: [fid, r_precision_top1, mm_dist, diversity]
  composition: [subseq_fid, subseq_r_precision_top1, trans_fid, peak_jerk, auj]
tradeoffs:
  - {x: composition.peak_jerk, y: composition.subseq_fid}
  - {x: composition.peak_jerk, y: t2m.fid}
  - {x: composition.auj, y: t2m.fid}
  - {x: composition.peak_jerk, y: t2m.r_precision_top1}

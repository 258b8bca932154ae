# The code masking fraction (paper §3.1 code masking; the paper gives no fraction) on
# HumanML3D: 0 (none), 0.05, 0.1, 0.2 (the full model) and 0.4, the clips' quality (FID,
# R-precision) against the smoothness of the joins (Peak Jerk, AUJ). The rule that picks
# the default is in docs/method.md ("Code masking"). Shares Tables 1-4's run root: full
# and no_code_masking are Table 3's.
config: ../configs/humanml3d/paper.yaml
set: {eval.evaluator: models/t2m_evaluator}
run_root: runs/sweeps/humanml3d
seeds: [1234]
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

# Paper Table 4: the mask transformer's token compression R (1, 2, 4) and its condition
# injection (in-context, adaLN-Zero, cross-attention) in the mask transformer alone and in
# both transformers, text-to-motion on HumanML3D. Every variant shares the full model's
# tokenizer and trains its own mask transformer (and residual, where it changes it).
config: ../configs/humanml3d/paper.yaml
run_root: runs/sweeps/humanml3d   # shared by Tables 1-4: the full model and its data are made once
seeds: [1234]
set: {eval.evaluator: models/t2m_evaluator}
protocols: [t2m]
variants:
  - name: full      # R = 2, cross-attention
  - name: R1
    set: {mask.compression: 1}
    train: [mask]
  - name: R4
    set: {mask.compression: 4}
    train: [mask]
  - name: in_context
    set: {mask.condition: in_context}
    train: [mask]
  - name: adaln_zero
    set: {mask.condition: adaln_zero}
    train: [mask]
  # The paper's text compares the injections "within the Mask Transformer and Residual
  # Transformers" (its Table 4 caption names the mask transformer): both changed together.
  - name: in_context_both
    set: {mask.condition: in_context, residual.condition: in_context}
    train: [mask, residual]
  - name: adaln_zero_both
    set: {mask.condition: adaln_zero, residual.condition: adaln_zero}
    train: [mask, residual]
report:
  t2m: [fid, r_precision_top1, r_precision_top3, mm_dist, diversity, multimodality]
paper:
  # Table 4 as the paper's text reads; R = 2 and cross-attention are one model.
  source: MotionStream paper (HumanML3D test set, 20 repetitions)
  t2m:
    full: {from: "Table 4, row Compress R = 2 (the same model as its row Cross-Attention)", fid: 0.057, r_precision_top1: 0.522, r_precision_top3: 0.806, mm_dist: 2.903, diversity: 9.303}
    R1: {from: "Table 4, row Baseline", fid: 0.077, r_precision_top1: 0.516, r_precision_top3: 0.803, mm_dist: 2.929, diversity: 9.310}
    R4: {from: "Table 4, row Compress R = 4", fid: 0.116, r_precision_top1: 0.510, r_precision_top3: 0.800, mm_dist: 2.959, diversity: 9.259}
    in_context: {from: "Table 4, row Baseline(In-context)", fid: 0.065, r_precision_top1: 0.499, r_precision_top3: 0.785, mm_dist: 3.028, diversity: 9.575}
    adaln_zero: {from: "Table 4, row adaLN-Zero", fid: 0.088, r_precision_top1: 0.441, r_precision_top3: 0.731, mm_dist: 3.377, diversity: 9.635}

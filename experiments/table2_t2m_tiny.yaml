# Paper Table 2 at tiny scale: the whole tiny pipeline (configs/tiny.yaml, the data
# scripts/run_tiny.sh makes) trained with 3 seeds, so the text-to-motion numbers come
# with their seed-to-seed spread. Seed 1234 is scripts/run_tiny.sh's run. About 35 min
# on 2 CPU cores. The paper's rows are HumanML3D numbers, shown for the layout only:
# the synthetic data and its evaluator make other scales.
run_root: runs/sweeps/humanml3d_tiny   # shared by the tiny Tables 1-4: the full model and its data are made once
seeds: [1234, 7, 11]
data: {clips: 1600, sequences: 60}
protocols: [t2m, composition, reconstruction]
variants:
  - name: full
report:
  t2m: [fid, r_precision_top1, r_precision_top2, r_precision_top3, mm_dist, diversity, multimodality]
  composition: [subseq_fid, subseq_r_precision_top1, subseq_mm_dist, trans_fid, peak_jerk, auj]
  reconstruction: [mpjpe_mm, feature_l1, fid]
paper:
  # The paper's text gives Table 2's caption, not its values. Its model is the full model
  # of Table 4, whose values the text gives.
  source: MotionStream paper (HumanML3D test set; a different data scale from ours)
  t2m:
    full: {from: "Table 4, row Compress R = 2 (the same model as its row Cross-Attention)", fid: 0.057, r_precision_top1: 0.522, r_precision_top3: 0.806, mm_dist: 2.903, diversity: 9.303}

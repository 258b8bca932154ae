# Paper Table 2: text-to-motion on HumanML3D, the full model (configs/humanml3d/paper.yaml)
# scored by the official evaluator (import it first: motionstream evaluator import ...,
# then keep the eval.evaluator below pointing at it). Paper-size: GPU nodes; see docs/training.md, "Training on a cluster".
config: ../configs/humanml3d/paper.yaml
run_root: runs/sweeps/humanml3d   # shared by Tables 1-4: the full model and its data are made once
seeds: [1234]
set: {eval.evaluator: models/t2m_evaluator}
protocols: [t2m, reconstruction]
variants:
  - name: full
report:
  t2m: [fid, r_precision_top1, r_precision_top2, r_precision_top3, mm_dist, diversity, multimodality]
paper:
  # The paper's text gives Table 2's caption, not its values. Its model is the full model
  # of Table 4, whose values the text gives.
  source: MotionStream paper (HumanML3D test set, 20 repetitions)
  t2m:
    full: {from: "Table 4, row Compress R = 2 (the same model as its row Cross-Attention)", fid: 0.057, r_precision_top1: 0.522, r_precision_top3: 0.806, mm_dist: 2.903, diversity: 9.303}

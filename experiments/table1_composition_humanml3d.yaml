# Paper Table 1: motion composition on HumanML3D (FlowMDM's protocol: eval.compositions
# may name FlowMDM's own humanml_test_set.json instead of the drawn compositions).
config: ../configs/humanml3d/paper.yaml
run_root: runs/sweeps/humanml3d   # shared by Tables 1-4: the full model and its data are made once
seeds: [1234]
set: {eval.evaluator: models/t2m_evaluator}
protocols: [composition]
variants:
  - name: full
report:
  composition: [subseq_fid, subseq_r_precision_top1, subseq_mm_dist, subseq_diversity, trans_fid, trans_diversity, peak_jerk, auj]
# No paper rows: the paper's text gives Table 1's caption, not its values.

# Paper Table 1 at tiny scale: HumanML3D-style composition (compositions of 32 test
# clips and sub-clips, each generated as one stream) on the synthetic data, 3 seeds.
run_root: runs/sweeps/humanml3d_tiny   # shared by the tiny Tables 1-4: the full model and its data are made once
seeds: [1234, 7, 11]
data: {clips: 1600, sequences: 60}
protocols: [composition]
variants:
  - name: full
report:
  composition: [subseq_fid, subseq_r_precision_top1, subseq_mm_dist, subseq_diversity, trans_fid, trans_diversity, peak_jerk, auj]
# No paper rows: the paper's text gives Table 1's caption, not its values.

# Paper Table 3 at tiny scale: the tokenizer's code masking and double-round training,
# and the memory tokens, on the synthetic data with 3 seeds; beside them our studies of
# the frames per token and of the paper's literal tokenizer loss (about an hour and a
# half on 2 CPU cores). A tokenizer variant trains its own transformers on its own
# tokens; the memory variant shares the tokenizer.
data: {clips: 1600, sequences: 60}
run_root: runs/sweeps/humanml3d_tiny   # shared by the tiny Tables 1-4: the full model and its data are made once
seeds: [1234, 7, 11]
protocols: [t2m, composition, reconstruction]
variants:
  - name: full
  - name: no_code_masking
    set: {tokenizer.code_mask_fraction: 0}
    train: [tokenizer, mask, residual, length]
  - name: no_double_round
    set: {train.tokenizer.double_round: false}
    train: [tokenizer, mask, residual, length]
  - name: no_memory_tokens
    set: {generate.memory_tokens: 0, train.mask.memory_prob: 0, train.residual.memory_prob: 0}
    train: [mask, residual]
  # Our study, not the paper's: the paper says only that downsampling directly compromises
  # reconstruction and gives no rate; 4 frames per token (the full model) is MoMask's.
  - name: frames_per_token_2
    set: {tokenizer.down_t: 1}
    train: [tokenizer, mask, residual, length]
  - name: frames_per_token_8
    set: {tokenizer.down_t: 3}
    train: [tokenizer, mask, residual, length]
  # The tokenizer objective as the paper writes it, L_vq = L_r + L_e + L_c: a learned
  # codebook (L_e), commitment weight 1, no extra position term. The full model trains
  # MoMask's recipe instead: EMA codebooks, commitment 0.02, a 0.5-weighted position term.
  - name: paper_loss
    set: {tokenizer.codebook_mode: loss, tokenizer.commitment_weight: 1, train.tokenizer.position_loss_weight: 0}
    train: [tokenizer, mask, residual, length]
report:
  t2m: [fid, r_precision_top1, mm_dist, diversity]
  composition: [subseq_fid, subseq_r_precision_top1, trans_fid, peak_jerk, auj]
  reconstruction: [mpjpe_mm, feature_l1, fid]
paper:
  # The paper's text gives Table 3's caption, not its values; its full model is Table 4's.
  source: MotionStream paper (HumanML3D test set; a different data scale from ours)
  t2m:
    full: {from: "Table 4, row Compress R = 2 (the same model as its row Cross-Attention)", fid: 0.057, r_precision_top1: 0.522, r_precision_top3: 0.806, mm_dist: 2.903, diversity: 9.303}

# MotionStream on BABEL (composition). Same models as HumanML3D; BABEL features are the
# user's preprocessing of AMASS into the HumanML3D layout at 30 fps.
base: ../humanml3d/paper.yaml
run_dir: runs/babel/paper

data:
  root: data/BABEL/HumanML3D      # per-segment clips in HumanML3D layout
  sequences: data/BABEL/sequences # train.json / val.json (BABEL v1.0) + features/<sid>.npy
  fps: 30.0
  min_frames: 40                  # paper §4.1: 40 to 200 frames for BABEL
  max_frames: 200

eval:
  transition_window: 30           # FlowMDM's BABEL transition window

#!/usr/bin/env bash
# One training stage, data-parallel over several nodes: one rank per task (one GPU each).
#   sbatch scripts/train_multinode.sbatch tokenizer --config configs/humanml3d/paper.yaml [--resume] [--set k=v ...]
# Each task reads its rank from SLURM (SLURM_PROCID, SLURM_NTASKS, SLURM_LOCALID) and meets
# the others at the first node of SLURM_JOB_NODELIST (train/distributed.h). The global
# batch train.<stage>.batch_size is split over the tasks; --resume continues the newest
# checkpoint, also with another number of tasks that divides it. The trainer checkpoints
# on SIGTERM, so a requeued job resumes where it stopped. Edit the #SBATCH lines for your
# cluster; `motionstream sweep --backend slurm` writes scripts of the same form.
#SBATCH --job-name=ms-train
#SBATCH --nodes=2
#SBATCH --ntasks-per-node=4
#SBATCH --gpus-per-task=1
#SBATCH --cpus-per-task=8
#SBATCH --time=48:00:00
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --output=%x.%j.log
set -euo pipefail
stage="${1:?usage: sbatch scripts/train_multinode.sbatch STAGE [train options]}"
shift
export OMP_WAIT_POLICY=PASSIVE
# srun of SLURM 22.05 and later does not take --cpus-per-task from the allocation: without
# this a task may be confined to one core.
export SRUN_CPUS_PER_TASK=${SLURM_CPUS_PER_TASK:-1}
export MASTER_PORT=$((20000 + SLURM_JOB_ID % 20000))
srun --kill-on-bad-exit=1 "${MOTIONSTREAM:-motionstream}" train "$stage" --set "threads=${SLURM_CPUS_PER_TASK:-1}" --resume "$@"

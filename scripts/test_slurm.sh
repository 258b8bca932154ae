#!/usr/bin/env bash
# The SLURM paths against a real scheduler: a one-node SLURM (Debian's slurm-wlm and
# munge) runs `motionstream sweep --backend slurm` to its report, a 2-task `srun`
# data-parallel training, and scripts/train_multinode.sbatch on one node.
#   scripts/test_slurm.sh [--build DIR] [--timeout SECONDS]
# Needs root (without it: exit 2, a skip): it installs slurm-wlm and munge when missing
# and runs the daemons as SlurmUser=root. A cluster that already answers `sinfo` is used
# as it is; otherwise it starts what is not running (munged, then slurmctld and slurmd on
# a slurm.conf of its own in a scratch folder: /etc/slurm is left alone) and stops what it
# started on exit. The scratch folder is removed on a pass and kept on a failure.
set -euo pipefail
cd "$(dirname "$0")/.."
repo=$PWD

usage() { echo "usage: $0 [--build DIR] [--timeout SECONDS]" >&2; exit 64; }
build=build
timeout_s=1800  # for the sweep's jobs to leave the queue
while [ $# -gt 0 ]; do
  case $1 in
    --build) [ $# -ge 2 ] || usage; build=$2; shift 2 ;;
    --timeout) [ $# -ge 2 ] || usage; timeout_s=$2; shift 2 ;;
    *) usage ;;
  esac
done
if [ "$(id -u)" != 0 ]; then
  echo "test_slurm.sh: skipped: needs root (it installs slurm-wlm and munge and runs slurmctld and slurmd as root)"
  exit 2
fi
ms=$(realpath "$build/motionstream")
[ -x "$ms" ] || { echo "test_slurm.sh: no $ms; build it first (scripts/setup.sh)" >&2; exit 1; }
export OMP_WAIT_POLICY=PASSIVE  # libgomp reads it at load time (docs/performance.md, "Threads"); sbatch and srun pass it on

scratch=$(mktemp -d /tmp/ms-slurm-test.XXXXXX)
started_pids=()   # daemons this script started, in start order
started_names=()
created_paths=()  # what this script created outside $scratch
summary=()

print_summary() {
  [ ${#summary[@]} -gt 0 ] || return 0
  echo
  echo "== test_slurm.sh summary ($(sinfo -V 2> /dev/null || echo "no SLURM"), $(nproc) cores)"
  printf '%s\n' "${summary[@]}"
}

cleanup() {
  local status=$? i
  print_summary
  # Jobs of a failed or interrupted run are not left behind in someone's queue.
  [ ! -s "$scratch/submitted_jobs" ] || xargs scancel < "$scratch/submitted_jobs" 2> /dev/null || true
  for ((i = ${#started_pids[@]} - 1; i >= 0; --i)); do
    kill "${started_pids[i]}" 2> /dev/null || true
    wait "${started_pids[i]}" 2> /dev/null || true
  done
  for ((i = ${#created_paths[@]} - 1; i >= 0; --i)); do rm -rf "${created_paths[i]}"; done
  if [ "$status" = 0 ]; then rm -rf "$scratch"; else echo "test_slurm.sh: FAILED; logs kept in $scratch"; fi
}
trap cleanup EXIT
trap 'exit 130' INT TERM

fail() { echo "FAIL: $*" >&2; exit 1; }
# start_daemon NAME COMMAND...: in the background (in the foreground mode of its own),
# output in $scratch/NAME.out, stopped by the trap.
start_daemon() {
  local name=$1
  shift
  "$@" > "$scratch/$name.out" 2>&1 &
  started_pids+=($!)
  started_names+=("$name")
}
now() { echo "$EPOCHREALTIME"; }
seconds_since() { awk -v a="$1" -v b="$(now)" 'BEGIN {printf "%.1f", b - a}'; }

# run_check NAME FUNCTION: the check in a subshell (its `fail` ends only it), timed, as a
# line of the summary with the detail it wrote to $scratch/detail.
failures=0
run_check() {
  local name=$1 start verdict=PASS
  start=$(now)
  echo "== $name"
  : > "$scratch/detail"
  if ! ("$2"); then verdict=FAIL; failures=$((failures + 1)); fi
  summary+=("$(printf '%-4s %-48s %7s s  %s' $verdict "$name" "$(seconds_since "$start")" "$(cat "$scratch/detail")")")
}

# ---- the packages, munge and the cluster (in this shell: the trap stops what they start)
install_packages() {
  command -v slurmctld > /dev/null && command -v slurmd > /dev/null && command -v sbatch > /dev/null &&
    command -v munged > /dev/null && return 0
  echo "== installing slurm-wlm and munge"
  # A package's postinst starts its daemon unless policy-rc.d says no: this script
  # starts and stops its own.
  local policy=/usr/sbin/policy-rc.d own_policy=0 status=0
  if [ ! -e $policy ]; then printf '#!/bin/sh\nexit 101\n' > $policy && chmod 755 $policy && own_policy=1; fi
  { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends slurm-wlm munge; } \
    > "$scratch/apt.log" 2>&1 || status=$?
  [ $own_policy = 0 ] || rm -f $policy
  [ $status = 0 ] || { tail -20 "$scratch/apt.log" >&2; fail "apt-get install slurm-wlm munge"; }
}

munge_works() { munge -n 2> /dev/null | unmunge > /dev/null 2>&1; }

start_munge() {
  munge_works && return 0
  if [ ! -e /etc/munge/munge.key ]; then
    mungekey --create --keyfile=/etc/munge/munge.key || fail "mungekey --create"
    created_paths+=(/etc/munge/munge.key)
    chown munge:munge /etc/munge/munge.key && chmod 600 /etc/munge/munge.key
  fi
  if [ ! -d /run/munge ]; then
    mkdir /run/munge && created_paths+=(/run/munge) && chown munge:munge /run/munge
  fi
  start_daemon munged setpriv --reuid=munge --regid=munge --init-groups munged --foreground
  local i
  for ((i = 0; i < 50; ++i)); do munge_works && return 0; sleep 0.2; done
  cat "$scratch/munged.out" >&2
  fail "munged did not start"
}

write_slurm_conf() {
  local host=$1 node
  mkdir -p "$scratch/state" "$scratch/spool"
  # slurmd -C: this machine's CPUs, topology and memory as slurmd will report them, so
  # the node is not drained for having less than configured.
  node=$(slurmd -C | head -1 | sed "s/^NodeName=[^ ]*/NodeName=$host/")
  cat > "$SLURM_CONF" << EOF
# One node for scripts/test_slurm.sh (removed with its scratch folder).
ClusterName=mstest
SlurmctldHost=$host
SlurmUser=root
AuthType=auth/munge
MpiDefault=none
MailProg=/bin/true
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
# CPUs, not cores or memory, are what a job takes: 2 single-CPU jobs run at once.
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
StateSaveLocation=$scratch/state
SlurmdSpoolDir=$scratch/spool
SlurmctldPidFile=$scratch/slurmctld.pid
SlurmdPidFile=$scratch/slurmd.pid
SlurmctldLogFile=$scratch/slurmctld.log
SlurmdLogFile=$scratch/slurmd.log
# Finished jobs stay in scontrol's view for the checks; a job whose dependency failed
# is cancelled rather than left pending for ever.
MinJobAge=3600
DependencyParameters=kill_invalid_depend
ReturnToService=2
$node State=UNKNOWN
PartitionName=test Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
}

start_cluster() {
  if sinfo -h > /dev/null 2>&1; then
    echo "== using the running cluster"
    return 0
  fi
  local host i state=
  host=$(hostname -s)
  export SLURM_CONF=$scratch/slurm.conf  # the daemons, the clients and (exported) the jobs read it
  write_slurm_conf "$host"
  start_daemon slurmctld slurmctld -D -f "$SLURM_CONF"
  start_daemon slurmd slurmd -D -f "$SLURM_CONF"
  for ((i = 0; i < 60; ++i)); do
    state=$(sinfo -h -n "$host" -o %t 2> /dev/null || true)
    [ "$state" = idle ] && return 0
    sleep 1
  done
  tail -20 "$scratch/slurmctld.log" "$scratch/slurmd.log" >&2 || true
  fail "node $host not idle after 60 s (state '$state')"
}

# ---- the sweep
sweep_name=slurm_smoke
sweep_file=$scratch/$sweep_name.yaml
sweep_root=$scratch/runs
sweep_tasks=16     # data, evaluator; tokenizer, residual, length: 2 seeds; mask, eval-t2m: 2 variants x 2 seeds
sweep_training=11  # evaluator; tokenizer, residual, length: 2 seeds; mask: 4

write_sweep() {
  local stage settings=
  for stage in tokenizer mask residual length evaluator; do
    settings+="  train.$stage.steps: 20
  train.$stage.validate_every: 20
  train.$stage.checkpoint_every: 20
  train.$stage.warmup_steps: 2
  train.$stage.log_every: 5
"
  done
  cat > "$sweep_file" << EOF
# Every kind of job of a sweep at its smallest: the data and the evaluator (single jobs),
# full's four stages over 2 seeds and R1's mask (arrays), the t2m protocol (an array of 4);
# 2 tasks a job, so every training command runs data-parallel under the job's srun.
run_root: $sweep_root
seeds: [1, 2]
set:
$settings  eval.repeats: 2
  eval.batch_size: 8
  eval.diversity_pairs: 8
  eval.mm_samples: 2
  eval.mm_repeats: 4
  eval.mm_pairs: 2
data: {clips: 120, sequences: 6}
protocols: [t2m]
variants:
  - name: full
  - name: R1
    set: {mask.compression: 1}
    train: [mask]
report:
  t2m: [fid, r_precision_top1, mm_dist]
paper:
  source: MotionStream paper, Table 4
  t2m: {R1: {fid: 0.102}}
slurm: [--time=00:30:00, --ntasks=2]
EOF
}

# Until the sweep's jobs have left the queue; at once on a job that can never run.
wait_for_sweep_jobs() {
  local deadline=$(($(date +%s) + timeout_s)) queued
  while :; do
    queued=$(squeue -h -o '%i %j %T %r' | awk -v prefix="ms-$sweep_name-" 'index($2, prefix) == 1')
    [ -n "$queued" ] || return 0
    grep -q DependencyNeverSatisfied <<< "$queued" && { echo "$queued" >&2; fail "a job's dependency failed"; }
    [ "$(date +%s)" -lt $deadline ] || { echo "$queued" >&2; fail "jobs still queued after $timeout_s s"; }
    sleep 5
  done
}

# How the submitted jobs (every array task) ended, as far as scontrol still holds them
# (MinJobAge): "16 COMPLETED".
job_states() {
  xargs -n1 scontrol -o show job < "$scratch/submitted_jobs" 2> /dev/null | grep -o 'JobState=[A-Z_]*' | sort |
    uniq -c | awk '{sub("JobState=", "", $2); printf "%s%s %s", sep, $1, $2; sep = ", "}'
}

check_sweep() {
  write_sweep
  cd "$scratch"
  "$ms" sweep "$sweep_file" --backend slurm > sweep_submit.log 2>&1 || { cat sweep_submit.log >&2; fail "sweep --backend slurm"; }
  sed -n 's/^submitted .* as \([0-9][0-9]*\)$/\1/p' sweep_submit.log > submitted_jobs
  [ "$(wc -l < submitted_jobs)" = 7 ] ||  # data, evaluator, tokenizer, mask, residual, length, eval-t2m
    { cat sweep_submit.log >&2; fail "expected 7 submissions"; }
  local waited=0 states
  (wait_for_sweep_jobs) || waited=1
  states=$(job_states)
  echo "sweep jobs: $states"
  # Every job of the plan is done: each task got to its last line, the stamp of the sweep
  # file's commands.
  "$ms" sweep "$sweep_file" --dry-run > sweep_after.log 2>&1 || { cat sweep_after.log >&2; fail "sweep --dry-run"; }
  if [ $waited != 0 ] || grep -q '^\[[0-9]*\] to do' sweep_after.log; then
    grep '^\[[0-9]*\] to do' sweep_after.log >&2 || true
    tail -n 15 "$sweep_root/slurm/$sweep_name/logs/"*.log >&2 || true
    fail "jobs of the plan not done after the SLURM run (jobs: $states)"
  fi

  local logs=$sweep_root/slurm/$sweep_name/logs parallel
  parallel=$(grep -l 'data-parallel over 2 ranks' "$logs"/*.log | wc -l)
  [ "$parallel" = $sweep_training ] ||
    fail "$parallel of the $sweep_training training tasks' logs in $logs say 'data-parallel over 2 ranks'"

  "$ms" report "$sweep_file" --out report > report.log 2>&1 || { cat report.log >&2; fail "report"; }
  local md=report/$sweep_name.md csv=report/$sweep_name.csv variant metric
  cat "$md"
  # Each variant's row over both seeds (no "(1 of 2 seeds run)", no missing "–"), the
  # paper's row, the real motions' and the paired difference.
  for variant in full R1; do
    grep "^| ours: $variant | [0-9]" "$md" | grep -vq -- '–' || fail "report: no complete row 'ours: $variant'"
    for metric in fid r_precision_top1 mm_dist; do
      grep -q "^t2m,ours,$variant,$metric,[^,]*,[^,]*,2$" "$csv" || fail "report: no t2m,ours,$variant,$metric of 2 seeds"
    done
  done
  grep -q '^| paper: R1 | 0.102 |' "$md" || fail "report: no row 'paper: R1'"
  grep -q '^| real motion | [0-9]' "$md" || fail "report: no row 'real motion'"
  grep -q '^| R1 − full | [-+0-9]' "$md" || fail "report: no row 'R1 − full'"
  echo "$states; $parallel trained on 2 ranks; report rows full, R1 (2 seeds), paper, real, R1 − full" > "$scratch/detail"
}

# ---- data-parallel training
dp=$scratch/dp

# The arguments of a 10-step tokenizer run of global batch 8 in RUN_DIR.
tokenizer_args() {
  local s=train.tokenizer.
  printf '%s\n' --run-dir "$1" --set "data.root=$dp/synthetic" --set ${s}batch_size=8 --set ${s}steps=10 \
    --set ${s}warmup_steps=2 --set ${s}validate_every=0 --set ${s}log_every=2 --set ${s}checkpoint_every=5 \
    --set distributed.timeout=60
}

make_dp_data() {
  [ -d "$dp/synthetic" ] && return 0
  mkdir -p "$dp"
  "$ms" synth --out "$dp/synthetic" --clips 40 --sequences 0 --seed 7 > "$dp/synth.log" 2>&1 ||
    { cat "$dp/synth.log" >&2; fail "synth"; }
}

# Rank 0 logged a world of 2 and wrote the last checkpoint and the metrics of 2 ranks.
check_rank_zero_outputs() {
  local run=$1 log=$2
  grep -q 'data-parallel over 2 ranks' "$log" || { tail -20 "$log" >&2; fail "$log: no 'data-parallel over 2 ranks'"; }
  [ -s "$run/tokenizer/checkpoints/step_00000010.pt" ] || fail "no $run/tokenizer/checkpoints/step_00000010.pt"
  grep -q '"communicated_mb_per_step"' "$run/tokenizer/metrics.jsonl" ||
    fail "$run/tokenizer/metrics.jsonl: no line of a data-parallel step"
}

# Each task says how its rank ended (srun -l labels its lines with the task), so a rank
# that did not run or failed shows; the port follows the sbatch scripts' rule.
check_srun_training() {
  make_dp_data
  local run=$dp/srun log=$dp/srun.log rank args
  mapfile -t args < <(tokenizer_args "$run")
  # shellcheck disable=SC2016  # expanded by each task's shell
  timeout 600 srun -N1 -n2 -l --kill-on-bad-exit=1 --time=10 bash -c \
    'export MASTER_PORT=$((20000 + SLURM_JOB_ID % 20000)); "$@"; status=$?
     echo "rank $SLURM_PROCID of $SLURM_NTASKS exited $status"; exit $status' \
    rank "$ms" train tokenizer "${args[@]}" > "$log" 2>&1 || { tail -20 "$log" >&2; fail "srun -N1 -n2 train tokenizer"; }
  for rank in 0 1; do
    grep -Eq "^ *$rank: rank $rank of 2 exited 0$" "$log" || { tail -20 "$log" >&2; fail "$log: no 'rank $rank of 2 exited 0'"; }
  done
  check_rank_zero_outputs "$run" "$log"
  echo "ranks 0 and 1 exited 0; world size 2; rank 0's checkpoint and metrics" > "$scratch/detail"
}

# The shipped script, its #SBATCH lines overridden for one node without GPUs (the command
# line wins over the script's lines).
check_multinode_sbatch() {
  make_dp_data
  local run=$dp/sbatch job args
  mapfile -t args < <(tokenizer_args "$run")
  cd "$dp"
  job=$(MOTIONSTREAM=$ms timeout 600 sbatch --parsable --wait --nodes=1 --ntasks-per-node=2 --cpus-per-task=1 \
          --gpus-per-task=0 --time=10 "$repo/scripts/train_multinode.sbatch" tokenizer "${args[@]}" 2> sbatch.err) ||
    { cat sbatch.err ms-train.*.log >&2 2> /dev/null; fail "sbatch scripts/train_multinode.sbatch"; }
  check_rank_zero_outputs "$run" "ms-train.$job.log"
  echo "job $job: 2 tasks; world size 2; rank 0's checkpoint and metrics" > "$scratch/detail"
}

# ---- run
start=$(now)
install_packages
start_munge
start_cluster
summary+=("$(printf '%-4s %-48s %7s s  %s' PASS "SLURM cluster up" "$(seconds_since "$start")" \
  "${started_names[*]:+started ${started_names[*]}; }$(sinfo -h -o 'partition %P: %D node, %c CPUs, %t')")")

run_check "sweep --backend slurm ($sweep_tasks tasks) + report" check_sweep
run_check "srun -N1 -n2 train tokenizer (10 steps)" check_srun_training
run_check "sbatch scripts/train_multinode.sbatch (1 node)" check_multinode_sbatch
[ $failures = 0 ]

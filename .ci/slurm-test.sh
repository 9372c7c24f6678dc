#!/usr/bin/env bash
# Generates a small dataset through a real Slurm (a single-node controller and daemon on
# 127.0.0.1, as in ../shared/docs/slurm-local.md): a 3-task job array plus the dependent
# finalize job, one task requeued mid-way, then checks the shards are byte-identical to a
# local run; then a tiny evaluation sweep over that dataset as a job array (one task per
# member) with the dependent report job; then a two-cell picking benchmark the same way. Needs root (it installs Debian's Slurm if missing). Usage: .ci/slurm-test.sh
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
suction="$root/target/release/suction"
[ -x "$suction" ] || cargo build --release -p suction-cli
eval_bin="$root/target/release/suction-eval"
[ -x "$eval_bin" ] || make build-eval
# suction-eval links the venv's libtorch; sbatch passes this environment to the jobs.
LD_LIBRARY_PATH="$(echo "$root"/.venv/lib/python3*/site-packages/torch/lib):${LD_LIBRARY_PATH:-}"
export LD_LIBRARY_PATH

if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends slurmctld slurmd slurm-client munge >/dev/null
fi

work=$(mktemp -d /tmp/suction-slurm.XXXXXX)
mkdir -p "$work"/{state,spool,run,log}
export SLURM_CONF="$work/slurm.conf"
mem=$(awk '/MemTotal/ {print int($2 / 1024 * 0.8)}' /proc/meminfo)
cat >"$SLURM_CONF" <<CONF
ClusterName=local
SlurmctldHost=localhost(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=cred_expire=5
MailProg=/bin/true
MpiDefault=none
SwitchType=switch/none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SchedulerType=sched/backfill
SchedulerParameters=batch_sched_delay=0,bf_interval=1,sched_interval=2
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
CommunicationParameters=NoInAddrAny
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldPidFile=$work/run/slurmctld.pid
SlurmdPidFile=$work/run/slurmd.pid
SlurmctldLogFile=$work/log/slurmctld.log
SlurmdLogFile=$work/log/slurmd.log
NodeName=localhost NodeAddr=127.0.0.1 CPUs=$(nproc) RealMemory=$mem State=UNKNOWN
PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP
CONF

pids=()
started_munge=0
stop() {
  timeout 20 scancel --full --user=root 2>/dev/null || true
  for _ in $(seq 50); do ls "$work"/spool/localhost_* >/dev/null 2>&1 || break; sleep 0.2; done
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  sleep 1
  for p in "${pids[@]}"; do kill -9 "$p" 2>/dev/null || true; done
  if [ "$started_munge" = 1 ] && [ -f /run/munge/munged.pid ]; then
    kill "$(cat /run/munge/munged.pid)" 2>/dev/null || true
  fi
}
trap stop EXIT

if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
  install -d -o munge -g munge -m 0755 /run/munge
  runuser -u munge -- /usr/sbin/munged
  started_munge=1
  for _ in $(seq 50); do munge -n 2>/dev/null | unmunge >/dev/null 2>&1 && break; sleep 0.1; done
fi
slurmctld -D >"$work/log/ctld.out" 2>&1 & pids+=($!)
slurmd -D -N localhost >"$work/log/d.out" 2>&1 & pids+=($!)
for _ in $(seq 100); do [ "$(sinfo -h -n localhost -o %T 2>/dev/null)" = idle ] && break; sleep 0.2; done
[ "$(sinfo -h -n localhost -o %T)" = idle ] || { echo "slurm node not idle"; cat "$work"/log/*; exit 1; }

out="$work/dataset"
read -r jid fid < <("$suction" slurm --preset tiny --examples 6000 --out "$out" --tasks 3 --parallel 2 --cpus-per-task 1 --time 00:10:00 --submit)
echo "array job $jid, finalize job $fid"
# Requeue one task once it runs: it must resume, not corrupt anything.
for _ in $(seq 100); do
  state=$(squeue -h -j "${jid}_1" -o %T 2>/dev/null || true)
  [ "$state" = RUNNING ] && { scontrol requeue "${jid}_1" || true; echo "requeued ${jid}_1"; break; }
  [ -z "$state" ] && break
  sleep 0.1
done
for _ in $(seq 600); do
  [ -z "$(squeue -h -j "$jid,$fid" 2>/dev/null)" ] && break
  sleep 0.5
done
scontrol -o show job "$fid" | grep -o 'JobState=[A-Z]*' || true
[ -f "$out/_SUCCESS" ] || { echo "no _SUCCESS"; cat "$out"/slurm/*.log; exit 1; }
"$suction" verify --out "$out"

local_out="$work/local"
"$suction" generate --preset tiny --examples 6000 --out "$local_out" --threads 1 2>/dev/null
for f in "$local_out"/part-*.parquet; do
  cmp "$f" "$out/$(basename "$f")"
done
cmp "$local_out/_manifest.json" "$out/_manifest.json"
echo "slurm: $(ls "$out"/part-*.parquet | wc -l) shards byte-identical to the local run"

sweep="$work/sweep"
read -r sj rj < <("$eval_bin" slurm --preset tiny --data "$out" --out "$sweep" --parallel 2 --cpus-per-task 1 --time 00:20:00 --submit)
echo "sweep array job $sj, report job $rj"
for _ in $(seq 1200); do
  [ -z "$(squeue -h -j "$sj,$rj" 2>/dev/null)" ] && break
  sleep 0.5
done
[ -f "$sweep/index.md" ] || { echo "no sweep report"; cat "$sweep"/slurm/*.log; exit 1; }
"$eval_bin" status --out "$sweep"
[ "$("$eval_bin" status --out "$sweep" | grep -c ' done$')" = 3 ] || { echo "members not done"; exit 1; }
grep -q "What this data shows" "$sweep/index.md"
echo "slurm: sweep of 3 members and its report written by the job array"

picking="$work/picking"
read -r pj prj < <("$eval_bin" picking --levels 1 --planners random,plane-fit --episodes 1 --out "$picking" --slurm --submit --time 00:10:00)
echo "picking array job $pj, report job $prj"
for _ in $(seq 600); do
  [ -z "$(squeue -h -j "$pj,$prj" 2>/dev/null)" ] && break
  sleep 0.5
done
[ -f "$picking/index.md" ] || { echo "no picking report"; cat "$picking"/slurm/*.log; exit 1; }
[ "$(ls "$picking"/episodes/level-1/*/episode-000.json | wc -l)" = 2 ] || { echo "picking episodes missing"; exit 1; }
grep -q "Success rate per attempt" "$picking/index.md"
echo "slurm: picking benchmark of 2 cells and its report written by the job array"
rm -rf "$work"

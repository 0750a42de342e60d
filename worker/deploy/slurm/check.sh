#!/usr/bin/env bash
# End-to-end check of the Slurm recipe on this machine: installs Debian's
# slurm-wlm and munge, starts a one-node cluster (no cgroups), renders a
# shipped scene with workers submitted by submit.sh, cancels one task
# mid-render, and checks the image is bit-identical to the embedded render.
# Every daemon it starts is stopped by PID. Needs root. Not part of .ci/run.
#   sudo bash worker/deploy/slurm/check.sh
set -euo pipefail
[ "$(id -u)" -eq 0 ] || { echo "error: run as root (it installs packages and starts daemons)" >&2; exit 1; }
repo=$(cd "$(dirname "$0")/../../.." && pwd)
work=$(mktemp -d /tmp/slurm-check.XXXXXX)
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  sleep 1
  for p in "${pids[@]}"; do kill -9 "$p" 2>/dev/null || true; done
}
trap cleanup EXIT
step() { echo "== $*"; }

step "packages"
DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm munge >/dev/null

step "munge"
mkdir -p /etc/munge /var/lib/munge /var/log/munge /run/munge
[ -s /etc/munge/munge.key ] || dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
chown -R munge:munge /etc/munge /var/lib/munge /var/log/munge /run/munge
chmod 0400 /etc/munge/munge.key
runuser -u munge -- /usr/sbin/munged --force
sleep 1
pids+=("$(cat /run/munge/munged.pid)")

step "slurm.conf (one node, $(nproc) CPUs)"
host=$(hostname -s)
mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm
cat > /etc/slurm/slurm.conf <<CONF
ClusterName=check
SlurmctldHost=$host
SlurmUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/slurmctld.log
SlurmdLogFile=$work/slurmd.log
ReturnToService=2
NodeName=$host CPUs=$(nproc) State=UNKNOWN
PartitionName=check Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
slurmctld -c -i
slurmd -c
for _ in $(seq 50); do [ -s "$work/slurmctld.pid" ] && [ -s "$work/slurmd.pid" ] && break; sleep 0.2; done
pids+=("$(cat "$work/slurmctld.pid")" "$(cat "$work/slurmd.pid")")
for _ in $(seq 50); do sinfo -h -o '%T' 2>/dev/null | grep -q idle && break; sleep 0.5; done
sinfo

step "build"
cd "$repo"
cargo build --release -q -p coordinator -p worker
export PATH="$repo/target/release:$PATH" WORKER_BIN="$repo/target/release/worker"
args=(scenes/cornell-box.gltf --width 128 --height 128 --tile-size 16 --max-depth 8 --spp 1024 -q)

step "embedded reference"
coordinator render "${args[@]}" -o "$work/ref.exr" --report "$work/ref.json" >/dev/null 2>&1

step "coordinator + 2 array tasks; one cancelled mid-render"
cd "$work"
head -c 24 /dev/urandom | base64 > token
coordinator render "$repo/${args[0]}" "${args[@]:1}" -o "$work/farm.exr" --report "$work/farm.json" \
  --listen 0.0.0.0:7177 --local-workers 0 --token-file token --lease-timeout 5 2> "$work/coordinator.log" &
pids+=("$!"); coord=$!
job=$("$repo/worker/deploy/slurm/submit.sh" "$host:7177" 2 1 --output="$work/slurm-%A_%a.out")
echo "array job $job"
sleep 4
squeue -h -j "$job" -o '%i %T'
scancel "${job}_1" && echo "cancelled task ${job}_1 while the render runs"
wait "$coord"
grep -h "rendered\|error" "$work/coordinator.log" || true
for _ in $(seq 60); do [ -z "$(squeue -h -j "$job")" ] && break; sleep 1; done
for f in "$work"/slurm-*.out; do echo "--- $(basename "$f")"; cat "$f"; done

step "checks"
ref=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["image_digest"])' "$work/ref.json")
got=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["image_digest"])' "$work/farm.json")
echo "embedded $ref"
echo "farm     $got"
[ "$ref" = "$got" ] || { echo "FAILED: the farm image differs"; exit 1; }
if grep -q $'\e\[' "$work"/slurm-*.out "$work/coordinator.log"; then echo "FAILED: ANSI codes in logs"; exit 1; fi
grep -q "released\|handed back" "$work/coordinator.log" "$work"/slurm-*.out && echo "the cancelled task handed its leases back"

step "a task that starts after the render ended"
late=$(GIVE_UP_AFTER=3 "$repo/worker/deploy/slurm/submit.sh" "$host:7177" 1 1 --output="$work/late-%A_%a.out" --export=ALL)
for _ in $(seq 60); do [ -z "$(squeue -h -j "$late")" ] && break; sleep 1; done
state=$(scontrol show job "$late" | grep -o 'JobState=[A-Z]*' | head -1)
cat "$work"/late-*.out
echo "late task: $state"
[ "$state" = "JobState=COMPLETED" ] || { echo "FAILED: a late task should complete with nothing to do"; exit 1; }
echo "all checks passed"

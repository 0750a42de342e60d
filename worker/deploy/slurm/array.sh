#!/usr/bin/env bash
# One worker per Slurm array task, using the task's cores. Submit it with
# submit.sh (which checks the request fits a node), from the directory that
# holds the token file:
#   coordinator render scene.gltf --listen 0.0.0.0:7000 --local-workers 0 --token-file token
#   worker/deploy/slurm/submit.sh login1:7000 32
# The worker binary must be readable on every compute node (a shared
# filesystem): set WORKER_BIN to its path (default: `worker` on PATH).
#SBATCH --job-name=entropy-tree-worker
#SBATCH --cpus-per-task=2
#SBATCH --time=02:00:00
set -uo pipefail
coordinator=${1:?usage: array.sh HOST:PORT (the coordinator)}
bin=${WORKER_BIN:-worker}
if ! command -v "$bin" >/dev/null 2>&1; then
  echo "error: worker binary '$bin' not found on $(hostname): put it on a shared filesystem and set WORKER_BIN=/path/to/worker" >&2
  exit 1
fi
token=${TOKEN_FILE:-token}
if [ ! -r "$token" ]; then
  echo "error: token file '$token' not readable on $(hostname) (run sbatch from the directory holding it, or set TOKEN_FILE)" >&2
  exit 1
fi
export NO_COLOR=1
"$bin" --coordinator "http://$coordinator" --threads "${SLURM_CPUS_PER_TASK:-0}" --token-file "$token" \
  --give-up-after "${GIVE_UP_AFTER:-15}" \
  --name "slurm-${SLURM_ARRAY_JOB_ID:-0}-${SLURM_ARRAY_TASK_ID:-0}"
status=$?
if [ "$status" -eq 3 ]; then
  # an array task that starts after the render ended has nothing to do
  echo "the coordinator at $coordinator is gone (the render has ended, or never started): nothing to do"
  exit 0
fi
exit "$status"

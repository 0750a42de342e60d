#!/usr/bin/env bash
# Submits N workers as a job array, after checking that the cores each task
# asks for exist on some node (Slurm accepts an impossible request and
# leaves it pending for ever).
#   worker/deploy/slurm/submit.sh HOST:PORT [TASKS=4] [CPUS_PER_TASK=2] [extra sbatch args…]
set -euo pipefail
coordinator=${1:?usage: submit.sh HOST:PORT [TASKS] [CPUS_PER_TASK] [sbatch args…]}
tasks=${2:-4}
cpus=${3:-2}
shift $(( $# < 3 ? $# : 3 ))
most=$(sinfo -h -o '%c' | tr -d '+' | sort -n | tail -1)
if [ -z "$most" ] || [ "$cpus" -gt "$most" ]; then
  echo "error: $cpus CPUs per task, but the largest node has ${most:-no} CPUs: pass a smaller CPUS_PER_TASK" >&2
  exit 1
fi
here=$(cd "$(dirname "$0")" && pwd)
exec sbatch --parsable --array="1-$tasks" --cpus-per-task="$cpus" "$@" "$here/array.sh" "$coordinator"

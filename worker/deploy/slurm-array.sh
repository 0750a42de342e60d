#!/usr/bin/env bash
# Workers as a Slurm job array: each array task is one worker using its
# allocated cores. Submit after starting the coordinator on a login node:
#   coordinator render scene.gltf --listen 0.0.0.0:7000 --local-workers 0 --token-file ~/.et-token
#   sbatch --array=1-32 worker/deploy/slurm-array.sh login1:7000
# Untested here (no cluster).
#SBATCH --job-name=entropy-tree-worker
#SBATCH --cpus-per-task=8
#SBATCH --time=02:00:00
set -euo pipefail
exec worker --coordinator "http://${1:?HOST:PORT of the coordinator}" \
  --threads "${SLURM_CPUS_PER_TASK:-0}" --token-file "$HOME/.et-token" \
  --name "slurm-${SLURM_ARRAY_JOB_ID:-0}-${SLURM_ARRAY_TASK_ID:-0}"

#!/usr/bin/env bash
# One part of a sharded cofls build. Submit as a job array; every task builds the shards
# s with s % N == I into the shared output directory and writes parts/part-I-of-N.json.
#
#   sbatch --array=0-3 tools/slurm/build-array.sbatch BUNDLE OUT [CONFIG]
#
#SBATCH --job-name=cofls-build
#SBATCH --cpus-per-task=2
#SBATCH --output=cofls-build-%A_%a.log
set -euo pipefail
bundle=$1
out=$2
config=${3:-}
cofls=${COFLS:-cofls}
args=(build --bundle "$bundle" --out "$out" --shard "${SLURM_ARRAY_TASK_ID}/${SLURM_ARRAY_TASK_COUNT}"
      --threads "${SLURM_CPUS_PER_TASK:-1}")
[ -n "$config" ] && args+=(--config "$config")
exec "$cofls" "${args[@]}"

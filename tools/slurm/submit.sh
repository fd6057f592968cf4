#!/usr/bin/env bash
# Submits a sharded cofls build: an N-task job array and a merge that runs only if every task
# succeeded. Prints the two job ids.
#
#   tools/slurm/submit.sh N BUNDLE OUT [CONFIG]
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
n=$1; bundle=$2; out=$3; config=${4:-}
array=$(sbatch --parsable --array=0-$((n - 1)) "$here/build-array.sbatch" "$bundle" "$out" $config)
merge=$(sbatch --parsable --dependency=afterok:"$array" --kill-on-invalid-dep=yes "$here/merge.sbatch" "$out")
echo "$array $merge"

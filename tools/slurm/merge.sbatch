#!/usr/bin/env bash
# Combines the parts of a sharded cofls build into out/manifest.json; refuses a missing part or
# parts built with different configs, inputs or versions. Submit with
# --dependency=afterok:<array job id>.
#
#SBATCH --job-name=cofls-merge
#SBATCH --output=cofls-merge-%j.log
set -euo pipefail
exec "${COFLS:-cofls}" merge --out "$1"

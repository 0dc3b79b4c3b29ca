#!/usr/bin/env bash
# Submits a haltere design study as a Slurm job array of N shards (each a
# slice of the design points) and its merge step (a job that starts when
# every task succeeded), and prints the two job ids: "ARRAY_JOBID MERGE_JOBID".
# Logs go to OUTDIR/logs/.
#
# Usage: scripts/slurm/submit_design_study.sh N OUTDIR [haltere design-study options...]
#   e.g. scripts/slurm/submit_design_study.sh 12 out/ds \
#            --config launch_configs/presets/behaviour_first_guess.yaml
# Extra sbatch options: SBATCH_OPTS="--partition=short --time=1:00:00".
# HALTERE: the haltere binary the jobs run (default: `haltere` on PATH); it
# must be reachable from every node, and OUTDIR must be on a shared
# filesystem. Relative paths in the options are resolved against the
# submitting directory (sbatch runs the jobs there).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
usage="usage: submit_design_study.sh N OUTDIR [haltere design-study options...]"
n=${1:?$usage}
out=${2:?$usage}
shift 2
[[ "$n" =~ ^[1-9][0-9]*$ ]] || { echo "submit_design_study.sh: N must be a positive integer, got '$n'" >&2; exit 2; }
mkdir -p "$out/logs"
out=$(cd "$out" && pwd)
# shellcheck disable=SC2086 # SBATCH_OPTS is a list of options
array=$(sbatch --parsable ${SBATCH_OPTS:-} --array="0-$((n - 1))" \
    --output="$out/logs/shard-%A_%a.out" \
    "$here/design_study_array.sbatch" "$out" "$@")
array=${array%%;*}
# shellcheck disable=SC2086
merge=$(sbatch --parsable ${SBATCH_OPTS:-} --dependency="afterok:$array" --kill-on-invalid-dep=yes \
    --output="$out/logs/merge-%j.out" \
    "$here/design_study_merge.sbatch" "$out" "$@")
merge=${merge%%;*}
echo "$array $merge"

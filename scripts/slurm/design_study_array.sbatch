#!/usr/bin/env bash
#SBATCH --job-name=haltere-design-study
#SBATCH --array=0-11
#SBATCH --cpus-per-task=1
#
# One shard of a haltere design study per task of a Slurm job array: task I
# of an array --array=0-(N-1) flies the design points ⌊I·P/N⌋..⌊(I+1)·P/N⌋
# of the P points (`haltere design-study --shard auto`), each into
# OUTDIR/points/point_KKKK.json. A point already finished (same study, same
# build) is not flown again, so re-submitting the array only flies the
# missing points.
#
# Usage (submit_design_study.sh does both steps):
#   sbatch --array=0-11 scripts/slurm/design_study_array.sbatch OUTDIR [haltere design-study options...]
#   sbatch --dependency=afterok:JOBID --kill-on-invalid-dep=yes \
#       scripts/slurm/design_study_merge.sbatch OUTDIR [the same options...]
#
# HALTERE: the haltere binary (default: `haltere` on PATH). The flights'
# threads follow --cpus-per-task (RAYON_NUM_THREADS, unless set).
set -euo pipefail
out=${1:?usage: design_study_array.sbatch OUTDIR [haltere design-study options...]}
shift
export RAYON_NUM_THREADS=${RAYON_NUM_THREADS:-${SLURM_CPUS_PER_TASK:-1}}
exec "${HALTERE:-haltere}" design-study "$@" --shard auto --out "$out"

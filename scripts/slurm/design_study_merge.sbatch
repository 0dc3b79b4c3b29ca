#!/usr/bin/env bash
#SBATCH --job-name=haltere-design-study-merge
#SBATCH --cpus-per-task=1
#
# The merge step of a sharded haltere design study, submitted to run after
# the whole array succeeded (--dependency=afterok:ARRAY_JOBID): checks that
# OUTDIR/points holds every point of this study (same options, same build),
# then writes design_study.json (the bytes of the unsharded run), the CSV,
# the figures and timing.json (`haltere design-study --summarize`). It
# refuses, writing no summary, if a point is missing or of another study.
#
# Usage: sbatch --dependency=afterok:JOBID --kill-on-invalid-dep=yes \
#            scripts/slurm/design_study_merge.sbatch OUTDIR [the array's design-study options...]
set -euo pipefail
out=${1:?usage: design_study_merge.sbatch OUTDIR [haltere design-study options...]}
shift
exec "${HALTERE:-haltere}" design-study "$@" --summarize --out "$out"

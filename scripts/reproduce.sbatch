#!/usr/bin/env bash
# Example SLURM array job for `cargo xtask reproduce` (see docs/reproducing.md, "On a cluster").
#
# Each array task computes one shard of the grid into $OUT/shard-K-of-N.jsonl (the shard is read
# from SLURM_ARRAY_TASK_ID / SLURM_ARRAY_TASK_COUNT / SLURM_ARRAY_TASK_MIN). A task that is
# preempted or times out can simply be resubmitted: it resumes where its file ends. When every
# task has finished, merge on any machine:
#
#   cargo xtask reproduce merge "$OUT" --out results
#
# Submit from the repository root, after building once on a login node
# (`cargo build --release -p xtask`), e.g.:
#
#   sbatch --array=1-8 scripts/reproduce.sbatch            # the full grid in 8 shards
#   QUICK=1 sbatch --array=1-3 scripts/reproduce.sbatch    # the reduced grid
#
#SBATCH --job-name=girl-reproduce
#SBATCH --cpus-per-task=2
#SBATCH --mem=2G
#SBATCH --time=00:30:00
#SBATCH --output=girl-reproduce-%A_%a.log

set -euo pipefail
OUT=${OUT:-results/shards}
SEED=${SEED:-2016}
EXTRA=()
if [ -n "${QUICK:-}" ]; then EXTRA+=(--quick); fi
# Experiments to run (default: all); every task must use the same list, seed and --quick.
read -r -a EXPERIMENTS <<< "${EXPERIMENTS:-all}"

# Pin rayon to the CPUs SLURM gave the task (oversubscription slows everything down).
export RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}
./target/release/xtask reproduce "${EXPERIMENTS[@]}" --seed "$SEED" "${EXTRA[@]}" \
  --out "$OUT" --no-progress

#!/bin/bash
# dapple-tiles.sbatch - one tile of a frame per Slurm array task (submitted by
# dapple-frame.sh, README "Farm"). Each task maps the prefiltered scene file
# from the farm's shared cache directory (no task prefilters; tasks on one node
# share its pages) and renders its window with `dappled render --tile`; the
# tile (EXR: float pixels, its window in its metadata) goes to DAPPLE_TILE_DIR.
#SBATCH --job-name=dapple-tiles
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
set -eu
: "${DAPPLE_FILE:?the prefiltered scene file (e.g. CACHE_DIR/ID.dapple)}"
: "${DAPPLE_TILE_DIR:?where the tiles go}"
: "${DAPPLE_WIDTH:?}" "${DAPPLE_HEIGHT:?}" "${DAPPLE_TILE_SIZE:?}"
: "${SLURM_ARRAY_TASK_ID:?run as an array job}"
DAPPLED=${DAPPLED:-dappled}
tx=$(( (DAPPLE_WIDTH + DAPPLE_TILE_SIZE - 1) / DAPPLE_TILE_SIZE ))
i=$SLURM_ARRAY_TASK_ID
x=$(( (i % tx) * DAPPLE_TILE_SIZE ))
y=$(( (i / tx) * DAPPLE_TILE_SIZE ))
w=$(( DAPPLE_WIDTH - x < DAPPLE_TILE_SIZE ? DAPPLE_WIDTH - x : DAPPLE_TILE_SIZE ))
h=$(( DAPPLE_HEIGHT - y < DAPPLE_TILE_SIZE ? DAPPLE_HEIGHT - y : DAPPLE_TILE_SIZE ))
# DAPPLE_ARGS: the render flags (--effect, --seed, --spp, ...), the same for every tile.
# shellcheck disable=SC2086
"$DAPPLED" render "$DAPPLE_FILE" --width "$DAPPLE_WIDTH" --height "$DAPPLE_HEIGHT" --tile "$x,$y,$w,$h" \
    --threads "${SLURM_CPUS_PER_TASK:-1}" ${DAPPLE_ARGS:-} -o "$DAPPLE_TILE_DIR/part-$(printf %06d "$i").exr" >/dev/null
# whole tiles only under the name the assembly reads
mv "$DAPPLE_TILE_DIR/part-$(printf %06d "$i").exr" "$DAPPLE_TILE_DIR/tile-$(printf %06d "$i").exr"

#!/bin/bash
# dapple-frame.sh - a frame rendered by Slurm: an array job of tiles
# (dapple-tiles.sbatch, one task a tile) and a job depending on it
# (afterok) that assembles them with `dapple assemble`. Prints the two job ids.
#
#   dapple-frame.sh FILE.dapple OUT.{png,exr,tiff,pfm} WIDTH HEIGHT [TILE_SIZE [RENDER FLAGS...]]
#
# FILE.dapple is the prefiltered scene in the farm's shared cache directory
# (`dappled serve --cache-dir`, or `dappled prefilter`); the tiles go beside
# OUT in OUT.tiles/ and are removed once assembled. DAPPLED and DAPPLE name
# the binaries (default: from PATH); SBATCH_FLAGS adds sbatch flags (e.g.
# --partition, --wait for the assembly). Every path must be visible on every node.
set -eu
[ $# -ge 4 ] || { sed -n '2,13p' "$0" | sed 's/^# \{0,1\}//'; exit 2; }
here=$(cd "$(dirname "$0")" && pwd)
file=$(realpath "$1") out=$(realpath -m "$2") width=$3 height=$4 tile=${5:-64}
shift $(( $# >= 5 ? 5 : 4 ))
tiles="$out.tiles"
mkdir -p "$tiles"
n=$(( ((width + tile - 1) / tile) * ((height + tile - 1) / tile) ))
DAPPLED=${DAPPLED:-$(command -v dappled || echo dappled)}
DAPPLE=${DAPPLE:-$(command -v dapple || echo dapple)}
export DAPPLE_FILE="$file" DAPPLE_TILE_DIR="$tiles" DAPPLE_WIDTH="$width" DAPPLE_HEIGHT="$height" \
    DAPPLE_TILE_SIZE="$tile" DAPPLE_ARGS="$*" DAPPLED
array=$(sbatch --parsable --export=ALL --array="0-$((n - 1))" --output="$tiles/slurm-%A_%a.out" \
    "$here/dapple-tiles.sbatch")
array=${array%%;*}
# shellcheck disable=SC2086
final=$(sbatch --parsable ${SBATCH_FLAGS:-} --export=ALL --dependency="afterok:$array" --job-name=dapple-assemble \
    --output="$tiles/slurm-assemble-%j.out" \
    --wrap="'$DAPPLE' --quiet assemble -o '$out' '$tiles'/tile-*.exr && rm -f '$tiles'/tile-*.exr '$tiles'/slurm-*.out && rmdir '$tiles'")
echo "$array ${final%%;*}"

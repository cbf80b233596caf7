#!/bin/sh
# Regenerates the seed inputs of the fuzz targets, fixtures/fuzz/NAME/seed-*,
# with the project's own tools (fmface, fmsynth, fmtrain of $FM_BUILD, default
# build): tiny faces, images, videos, setup directories and models, a few
# hundred KB in all. Crash reproducers (fixtures/fuzz/NAME/crash-*) are kept.
#   sh fuzz/seeds.sh          (from the top of the tree, after make)
set -eu
B=${FM_BUILD:-build}/bin
O=fixtures/fuzz
T=$(mktemp -d "${TMPDIR:-/tmp}/fmseeds.XXXXXX")
trap 'rm -rf "$T"' EXIT
for d in model fmf image source pts setup; do
    mkdir -p "$O/$d"
    rm -f "$O/$d"/seed-*
done

# faces: the procedural head, and the two tiny OBJ / ICT fixtures imported
"$B/fmface" synth "$T/head.fmf" >/dev/null 2>&1
"$B/fmface" import obj fixtures/face/objdir "$O/fmf/seed-objdir.fmf" >/dev/null 2>&1
"$B/fmface" import ict fixtures/face/ict "$O/fmf/seed-ict.fmf" >/dev/null 2>&1

# setup shots and videos, a few pixels wide
S="--size 32x24 --seed 3"
"$B/fmsynth" setup --model "$T/head.fmf" --out "$T/png" $S --format png >/dev/null 2>&1
"$B/fmsynth" setup --model "$T/head.fmf" --out "$T/jpg" $S --gray --format jpg >/dev/null 2>&1
"$B/fmsynth" setup --model "$T/head.fmf" --out "$T/ppm" $S --format pnm >/dev/null 2>&1
"$B/fmsynth" setup --model "$O/fmf/seed-ict.fmf" --out "$T/ict" --size 64x48 --gray --format pnm \
    >/dev/null 2>&1
"$B/fmsynth" video --model "$T/head.fmf" --out "$O/source/seed-gray.y4m" --gt "$T/v1.csv" \
    --frames 3 $S >/dev/null 2>&1
"$B/fmsynth" video --model "$T/head.fmf" --out "$O/source/seed-color.y4m" --gt "$T/v2.csv" \
    --frames 2 $S --color >/dev/null 2>&1

cp "$T/png/shot00_neutral_office.png" "$O/image/seed-rgb.png"
cp "$T/jpg/shot00_neutral_office.jpg" "$O/image/seed-gray.jpg"
cp "$T/ppm/shot00_neutral_office.ppm" "$O/image/seed-rgb.ppm"
cp "$T/ict/shot00_neutral_office.pgm" "$O/image/seed-gray.pgm"
# an MJPEG stream is JPEG frames back to back
cat "$T/jpg/shot00_neutral_office.jpg" "$T/jpg/shot18_kiss_office.jpg" \
    "$T/jpg/shot31_smile_office.jpg" > "$O/source/seed-three.mjpeg"
cp "$T/png/shot18_kiss_office.png" "$O/source/seed-one.png"
# fuzz_source reads an input whose size is a multiple of 3 from standard
# input: an MJPEG stream of as many shots as that takes, and a Y4M whose
# header and frame sizes are (102x100 gray: 57 + 10206 bytes)
: > "$T/stdin.mjpeg"
for s in 00 05 10 18 25 31 40 50; do
    cat "$T/jpg/shot${s}_"*.jpg >> "$T/stdin.mjpeg"
    [ $(( $(wc -c < "$T/stdin.mjpeg") % 3 )) -eq 0 ] && break
done
cp "$T/stdin.mjpeg" "$O/source/seed-stdin.mjpeg"
"$B/fmsynth" video --model "$T/head.fmf" --out "$O/source/seed-stdin.y4m" --gt "$T/v3.csv" \
    --frames 1 --size 102x100 --seed 3 >/dev/null 2>&1
for f in "$O/source/seed-stdin".*; do
    [ $(( $(wc -c < "$f") % 3 )) -eq 0 ] || { echo "seeds.sh: $f is not read from stdin" >&2; exit 1; }
done
cp "$T/png/shot00_neutral_office.pts" "$O/pts/seed-68.pts"
cp "$T/ict/shot32_laugh_office.pts" "$O/pts/seed-18.pts"

# a setup folder packed as fuzz_setup.c reads it: "=== NAME" lines
# (each file's bytes, then the newline that the next header line takes)
pack() { # DIR SHOT...
    dir=$1
    shift
    printf '=== setup.ini\n'
    cat "$dir/setup.ini"
    printf '\n=== manifest.tsv\n'
    head -n 1 "$dir/manifest.tsv"
    for s in "$@"; do grep "^$s" "$dir/manifest.tsv"; done
    for s in "$@"; do
        for f in "$dir/$s".*; do
            printf '\n=== %s\n' "$(basename "$f")"
            cat "$f"
        done
    done
}
pack "$T/ict" shot00_neutral_office shot18_kiss_office shot32_laugh_office > "$O/setup/seed-ict-pgm"
pack "$T/jpg" shot00_neutral_office shot31_smile_office > "$O/setup/seed-head-jpg"

# models: the hand-made one of the runtime tests, and two tiny trained ones
# (8- and 16-bit bins, with the contour and verifier sections; TINY leaves
# the 2D refinement out, which the last seed has)
cp fixtures/runtime/hand-model.bin "$O/model/seed-hand.bin"
TINY="-q --threads 1 --stages 2 --points 8 --ferns 3 --aug-grid 1 --aug-rot 1 --aug-expr 1 --verify-ferns 4 --refine2d 0"
"$B/fmtrain" $TINY --depth 3 --bits 16 --no-hist-norm "$T/ict" "$O/model/seed-ict16.bin" >/dev/null 2>&1
"$B/fmsynth" setup --model "$T/head.fmf" --out "$T/head64" --size 64x48 --gray --format pnm >/dev/null 2>&1
"$B/fmtrain" $TINY --depth 2 --contour-cand 3 "$T/head64" "$O/model/seed-head8.bin" >/dev/null 2>&1
# and one with a small 2D refinement section (after the verifier), its
# moves in a basis (rank 1: the most a basis of 2 ferns saves bytes at) and plain
"$B/fmtrain" $TINY --depth 2 --contour-cand 3 --refine2d 1 --refine2d-ferns 2 --refine2d-points 6 \
    --refine2d-depth 2 --refine2d-samples 2 --refine2d-rank 1 "$T/head64" "$O/model/seed-head8-r2d.bin" \
    >/dev/null 2>&1
"$B/fmtrain" $TINY --depth 2 --contour-cand 3 --refine2d 1 --refine2d-ferns 2 --refine2d-points 6 \
    --refine2d-depth 2 --refine2d-samples 2 --refine2d-rank off "$T/head64" "$O/model/seed-head8-r2dp.bin" \
    >/dev/null 2>&1
# models: the hand-made one of the runtime tests, and tiny trained ones
# (8- and 16-bit bins, with the contour and verifier sections; plain bins,
# and bins in a basis of rank 3: docs/model-format.md "Bin basis")
cp fixtures/runtime/hand-model.bin "$O/model/seed-hand.bin"
TINY="-q --threads 1 --stages 2 --points 8 --ferns 3 --aug-grid 1 --aug-rot 1 --aug-expr 1 --verify-ferns 4"
"$B/fmtrain" $TINY --depth 3 --bits 16 --no-hist-norm --bin-rank off "$T/ict" "$O/model/seed-ict16.bin" >/dev/null 2>&1
"$B/fmsynth" setup --model "$T/head.fmf" --out "$T/head64" --size 64x48 --gray --format pnm >/dev/null 2>&1
"$B/fmtrain" $TINY --depth 2 --contour-cand 3 --bin-rank off "$T/head64" "$O/model/seed-head8.bin" >/dev/null 2>&1
for m in ict16 head8; do # the same ferns, their bins in a basis
    "$B/fmtrain" --rebasis -q --bin-rank 3 "$O/model/seed-$m.bin" "$O/model/seed-${m}b.bin" >/dev/null 2>&1
done
du -sh "$O"

#!/bin/sh
# cv_room_light.sh LIGHT - fmtrain --room-video on a real face (docs/results.md,
# "Lighting on a real face"). For every fold f of bench_cv_talking, the room
# clip is fold f+1's frames (mod 5) under CV_LIGHT=LIGHT, with no labels,
# tracked by fold f's `--relight 8` model (tag rl8, trained first by
# bench_cv_talking with CV_TRAIN_OPTS="--relight 8"); the room model
# (tag rl8room_LIGHT) is then scored on fold f under the same light.
# Environment: FM_DATA, FM_BUILD (default build), FM_TMP (default /tmp),
# CV_SEED (default 1); CV_BASE (default rl8): the tag of the first models,
# CV_ROOM_OPTS (default none): more fmtrain options of the room models (e.g.
# the first models' --relight-falloff), whose tag is then CV_BASEroom_LIGHT.
# Needs ../shared's Talking Face: skipped without it.
set -eu
L=${1:?usage: cv_room_light.sh side|top|dim|harsh}
DATA=${FM_DATA:-../shared/data}; BUILD=${FM_BUILD:-build}; TMP=${FM_TMP:-/tmp}; S=${CV_SEED:-1}
B0=${CV_BASE:-rl8}; OPTS=${CV_ROOM_OPTS:-}
TF=$DATA/talking-face; R=$TMP/cv_talking; CLIPS=$TMP/cv_room_clips_$L
[ -d "$TF" ] || { echo "skipped: $TF not found (set FM_DATA)"; exit 0; }
for f in 0 1 2 3 4; do
    [ -f "$R/$B0/fold$f/model_s$S.bin" ] || { echo "cv_room_light: $R/$B0/fold$f/model_s$S.bin missing: run bench_cv_talking with CV_TAG=$B0 (CV_TRAIN_OPTS=\"--relight 8 ...\") first" >&2; exit 1; }
done
mkdir -p "$CLIPS"
# every fold's frames under the light, as PGM (the same change the bench tracks)
FM_DATA=$DATA FM_BUILD=$BUILD FM_TMP=$TMP CV_SEEDS=$S CV_TAG=$B0 CV_REUSE=1 CV_LIGHT=$L CV_LIGHT_CLIPS=$CLIPS \
    "$BUILD/bench/bench_cv_talking" >/dev/null
for f in 0 1 2 3 4; do
    c=$(( (f + 1) % 5 )); a=$((c * 100)); D=$CLIPS/fold$c; O=$R/${B0}room_$L/fold$f
    mkdir -p "$D" "$O"
    i=$a; while [ $i -le $((a + 99)) ]; do n=$(printf %05d $i); ln -sf "../${L}_$n.pgm" "$D/$n.pgm"; i=$((i + 1)); done
    "$BUILD/bin/fmtrack" --model "$R/$B0/fold$f/model_s$S.bin" --init-pts "$TF/points/franck_$(printf %05d $a).pts" \
        --csv "$O/clip.csv" --quiet "$D"
    # shellcheck disable=SC2086 # OPTS: separate options
    [ -f "$O/model_s$S.bin" ] || "$BUILD/bin/fmtrain" -q --seed "$S" --relight 8 $OPTS --room-video "$D" \
        --room-track "$O/clip.csv" "$R/$B0/fold$f/setup" "$O/model_s$S.bin" >"$O/train.log"
done
FM_DATA=$DATA FM_BUILD=$BUILD FM_TMP=$TMP CV_SEEDS=$S CV_TAG=${B0}room_$L CV_REUSE=1 CV_LIGHT=$L \
    "$BUILD/bench/bench_cv_talking"

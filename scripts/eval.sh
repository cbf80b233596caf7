#!/bin/sh
# scripts/eval.sh - `make eval`: the paper's tables measured on this project,
# with the project's own tools only, into a report folder:
#   1. the procedural user        fmface synth (or fmeval face)
#   2. setups                     fmsynth setup, one lighting and three lightings
#   3. regressors                 fmtrain: Basic, Basic+AD, Basic+HN, Basic+AD+HN,
#                                 Basic+AD180+HN, and with relighting (+RL, EVAL_SEEDS)
#   4. test videos                fmsynth video: talk and free motion under office
#                                 and under every lighting no setup used
#   5. tracking and scoring       fmtrack, fmeval compare, fmbench
#   6. peers                      dlib's ERT, when libdlib-dev is installed
#   7. real video                 Talking Face, when ../shared/data/talking-face exists
#   8. report                     EVAL_OUT/report.md and EVAL_OUT/results_*.svg
#
# Environment (all optional):
#   FM_BUILD=build        the build folder (tools in $FM_BUILD/bin)
#   EVAL_OUT=$FM_BUILD/eval   the report folder (emptied first)
#   EVAL_FRAMES=300       frames per synthetic test video
#   EVAL_UNSEEN=side,backlight,sun_harsh,warm_dim  the test lightings (no setup uses them)
#   EVAL_SEEDS=1,2,3      fmtrain seeds of the relighting rows (+RL)
#   EVAL_RELIGHT=N        their fmtrain --relight (default 8; fmtrain itself defaults to 0)
#   EVAL_TRAIN_OPTS=""    extra fmtrain options (e.g. "--stages 4 --ferns 60")
#   EVAL_QUICK=1          small parameters (a smoke run of a few minutes)
#   EVAL_DLIB=auto|0      the dlib peer (auto: when pkg-config finds dlib-1)
#   EVAL_TALKING_FACE=../shared/data/talking-face   EVAL_ICT=../shared/data/ict-facekit-lite
# Optional dependencies: libdlib-dev + g++ (the peer). Nothing else beyond
# the project's own build.
set -eu

B=${FM_BUILD:-build}
BIN=$B/bin
OUT=${EVAL_OUT:-$B/eval}
FRAMES=${EVAL_FRAMES:-300}
UNSEEN=${EVAL_UNSEEN:-side,backlight,sun_harsh,warm_dim}
SEEDS=${EVAL_SEEDS:-1,2,3}
RELIGHT=${EVAL_RELIGHT:-8}
TRAIN_OPTS=${EVAL_TRAIN_OPTS:-}
QUICK=${EVAL_QUICK:-0}
DLIB=${EVAL_DLIB:-auto}
TF=${EVAL_TALKING_FACE:-../shared/data/talking-face}
ICT=${EVAL_ICT:-../shared/data/ict-facekit-lite}
SEED=7
LIGHTS3=office,outdoor,dim
if [ "$QUICK" = 1 ]; then
    TRAIN_OPTS="--stages 3 --ferns 40 --points 150 $TRAIN_OPTS"
    FRAMES=${EVAL_FRAMES:-100}
    export DLIB_ERT_TREES=${DLIB_ERT_TREES:-50} DLIB_ERT_CASCADE=${DLIB_ERT_CASCADE:-6}
fi

for t in fmface fmsynth fmtrain fmtrack fmeval fmbench; do
    if [ ! -x "$BIN/$t" ]; then
        echo "eval: $BIN/$t is missing: run make first" >&2
        exit 1
    fi
done
case $OUT in
/*) ;;
*) OUT=$(pwd)/$OUT ;;
esac
rm -rf "$OUT"
mkdir -p "$OUT"
LOG=$OUT/log
mkdir -p "$LOG"
start=$(date +%s)
step() { echo; echo "== eval: $* ($(($(date +%s) - start)) s)"; }
now() { date +%s.%N; }
elapsed() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.1f", b - a }'; }
notes=$OUT/notes.txt
: >"$notes"
note() { echo "$*" | tee -a "$notes" >&2; }

# The first frame's landmarks of a ground-truth CSV as .pts (the runtime has
# no face detector; the tracker starts from them).
first_pts() {
    awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) col[$i] = i; next }
             NR == 2 { n = 0; while (("x" n) in col) n++
                       print "version: 1"; print "n_points: " n; print "{"
                       for (k = 0; k < n; k++) print $(col["x" k]), $(col["y" k])
                       print "}"; exit }' "$1" >"$2"
}

# ---------------------------------------------------------------------------
step "1/8 the procedural user"
if "$BIN/fmface" synth "$OUT/user.fmf" --seed "$SEED" 2>"$LOG/fmface_synth.txt"; then
    USER_FROM="fmface synth --seed $SEED"
else
    note "note: 'fmface synth' failed ($(head -1 "$LOG/fmface_synth.txt")); the user comes from 'fmeval face' (the same fmf_face_synth)"
    "$BIN/fmeval" face "$OUT/user.fmf" --seed "$SEED"
    USER_FROM="fmeval face --seed $SEED"
fi

# ---------------------------------------------------------------------------
step "2/8 setups: office; $LIGHTS3"
"$BIN/fmsynth" setup --model "$OUT/user.fmf" --out "$OUT/setup_1l" --lighting office \
    --seed "$SEED" --identity zero 2>"$LOG/setup_1l.txt"
"$BIN/fmsynth" setup --model "$OUT/user.fmf" --out "$OUT/setup_3l_all" --lighting "$LIGHTS3" \
    --seed "$SEED" --identity zero 2>"$LOG/setup_3l_all.txt"
# Three lightings with the same 60 shots (the paper: ~60 images in three
# environments): shot i keeps lighting i mod 3, so both setups have 60 shots
# and the same number of training samples.
S3=$OUT/setup_3l
mkdir -p "$S3"
ln -s ../setup_3l_all/model.fmf "$S3/model.fmf"
cp "$OUT/setup_3l_all/setup.ini" "$S3/setup.ini"
awk -F'\t' -v lights="$LIGHTS3" '
    BEGIN { nl = split(lights, L, ",") }
    NR == 1 { for (i = 1; i <= NF; i++) col[$i] = i; print; next }
    /^#/ || NF == 0 { next }
    { img = $(col["image"]); s = img; sub(/^shot/, "", s); sub(/_.*/, "", s)
      if ($(col["lighting"]) == L[(s + 0) % nl + 1]) print }' \
    "$OUT/setup_3l_all/manifest.tsv" >"$S3/manifest.tsv"
tail -n +2 "$S3/manifest.tsv" | cut -f1 | while read -r img; do
    ln -s "../setup_3l_all/$img" "$S3/$img"
    ln -s "../setup_3l_all/${img%.*}.pts" "$S3/${img%.*}.pts"
done
n3=$(($(wc -l <"$S3/manifest.tsv") - 1))
echo "eval: setup_3l: $n3 shots ($(tail -n +2 "$S3/manifest.tsv" | cut -f3 | sort | uniq -c | awk '{ printf "%s %s; ", $1, $2 }'))"

# ---------------------------------------------------------------------------
step "3/8 the paper's four regressors, a fifth and relighting (fmtrain $TRAIN_OPTS)"
# name setup fmtrain-options(comma-separated, - = none) label
# The fifth, Basic+AD180+HN: every shot under all three lightings (180 shots),
# augmentation cut to 3 rotations and 1 expression per other shot so that the
# sample count (133 740) stays near the others' 150 300. The paper's rows
# train without relighting (--relight 0); the +RL rows with fmtrain's
# relighting (docs/training.md, "Relighting"), one per seed of EVAL_SEEDS.
cat >"$OUT/regressors.txt" <<EOF
basic setup_1l --no-hist-norm,--relight,0 Basic
ad setup_3l --no-hist-norm,--relight,0 Basic+AD
hn setup_1l --relight,0 Basic+HN
adhn setup_3l --relight,0 Basic+AD+HN
ad180hn setup_3l_all --aug-rot,3,--aug-expr,1,--relight,0 Basic+AD180+HN
EOF
rlopt=
[ -z "$RELIGHT" ] || rlopt="--relight,$RELIGHT,"
for sd in $(echo "$SEEDS" | tr ',' ' '); do
    echo "rl1l_s$sd setup_1l $rlopt--seed,$sd Basic+HN+RL(seed$sd)" >>"$OUT/regressors.txt"
    echo "rl3l_s$sd setup_3l $rlopt--seed,$sd Basic+AD+HN+RL(seed$sd)" >>"$OUT/regressors.txt"
done
while read -r name setup hn label; do
    opt=
    [ "$hn" = - ] || opt=$(echo "$hn" | tr ',' ' ')
    echo "eval: training $label ($setup $opt)"
    t0=$(now)
    # shellcheck disable=SC2086
    "$BIN/fmtrain" $opt $TRAIN_OPTS "$OUT/$setup" "$OUT/model_$name.bin" \
        >"$LOG/train_$name.txt" 2>"$LOG/train_${name}_progress.txt"
    t1=$(now)
    echo "$(elapsed "$t0" "$t1")" >"$LOG/train_${name}_wall.txt"
    grep '^train:' "$LOG/train_$name.txt" | sed 's/^/  /'
done <"$OUT/regressors.txt"

# ---------------------------------------------------------------------------
step "4/8 test videos ($FRAMES frames; office (seen) and unseen $UNSEEN)"
# name motion lighting seed: talk and free motion under office (the seen
# lighting) and under every unseen one. One seed per motion, so that every
# lighting shows the same head motion and expressions: Table 4's ratio to the
# seen lighting then measures the light, not a harder motion (with a seed per
# video the backlight free-motion video turned to yaw -36 deg, the office one
# to 19 deg; docs/results.md)
: >"$OUT/videos.txt"
for light in office $(echo "$UNSEEN" | tr ',' ' '); do
    for motion in talk free; do
        vseed=107
        [ "$motion" = talk ] || vseed=108
        echo "${motion}_$light $motion $light $vseed" >>"$OUT/videos.txt"
    done
done
while read -r v motion light seed; do
    "$BIN/fmsynth" video --model "$OUT/user.fmf" --out "$OUT/$v.y4m" --gt "$OUT/${v}_gt.csv" \
        --frames "$FRAMES" --motion "$motion" --lighting "$light" --seed "$seed" --identity zero \
        2>"$LOG/video_$v.txt"
    first_pts "$OUT/${v}_gt.csv" "$OUT/${v}_first.pts"
done <"$OUT/videos.txt"

# ---------------------------------------------------------------------------
step "5/8 tracking and scoring"
track() { # model video out.csv
    "$BIN/fmtrack" --model "$1" --init-pts "$OUT/${2}_first.pts" "$OUT/$2.y4m" --csv "$3" --landmarks \
        2>"$LOG/$(basename "$3" .csv).txt"
}
score() { # video track.csv label [extra fmeval options] -> markdown row on stdout
    v=$1 csv=$2 label=$3
    shift 3
    "$BIN/fmeval" compare "$OUT/${v}_gt.csv" "$csv" --format markdown --label "$label" "$@" | sed 's/nan/-/g'
}
while read -r name setup hn label; do
    while read -r v motion light seed; do
        track "$OUT/model_$name.bin" "$v" "$OUT/track_${name}_$v.csv"
        # a model that never starts on a video (every frame lost) has nothing
        # to score: its cell is '-' and its frames count as lost
        "$BIN/fmeval" compare "$OUT/${v}_gt.csv" "$OUT/track_${name}_$v.csv" \
            --per-frame "$OUT/err_${name}_$v.csv" >"$LOG/score_${name}_$v.txt" 2>&1 ||
            note "note: $label on $v: no frame scored ($(tail -1 "$LOG/score_${name}_$v.txt"))"
    done <"$OUT/videos.txt"
done <"$OUT/regressors.txt"

# The room-calibrated runs (fmtrain --room-video; docs/training.md, "Copies near
# the room's light"): for each seed and lighting, the clip of one motion as
# the setup_1l relighting model tracked it calibrates a room model, which then
# tracks the other motion's clip of that lighting (no clip is both).
ROOM_RUNS=
if [ -n "$RELIGHT" ] && [ "$RELIGHT" -gt 0 ]; then
    step "5b/8 room-calibrated relighting models (fmtrain --room-video)"
    for sd in $(echo "$SEEDS" | tr ',' ' '); do
        ROOM_RUNS="$ROOM_RUNS room1l_s$sd"
        for light in office $(echo "$UNSEEN" | tr ',' ' '); do
            for cal in talk free; do
                sc=free
                [ $cal = talk ] || sc=talk
                m=$OUT/model_room_${cal}_${light}_s$sd.bin
                # shellcheck disable=SC2086
                if ! "$BIN/fmtrain" -q --relight "$RELIGHT" --seed "$sd" $TRAIN_OPTS \
                    --room-video "$OUT/${cal}_$light.y4m" --room-track "$OUT/track_rl1l_s${sd}_${cal}_$light.csv" \
                    "$OUT/setup_1l" "$m" >"$LOG/train_room_${cal}_${light}_s$sd.txt" 2>&1; then
                    note "note: the room-calibrated row is left out: fmtrain --room-video failed on ${cal}_$light, seed $sd ($(tail -1 "$LOG/train_room_${cal}_${light}_s$sd.txt"))"
                    ROOM_RUNS=
                    break 3
                fi
                track "$m" "${sc}_$light" "$OUT/track_room1l_s${sd}_${sc}_$light.csv"
                "$BIN/fmeval" compare "$OUT/${sc}_${light}_gt.csv" "$OUT/track_room1l_s${sd}_${sc}_$light.csv" \
                    --per-frame "$OUT/err_room1l_s${sd}_${sc}_$light.csv" \
                    >"$LOG/score_room1l_s${sd}_${sc}_$light.txt" 2>&1 ||
                    note "note: the room model of seed $sd on ${sc}_$light: no frame scored"
            done
        done
    done
fi

step "fmbench (per-frame time, memory)"
"$BIN/fmbench" "$OUT/model_adhn.bin" "$OUT/talk_office.y4m" --pts "$OUT/talk_office_first.pts" \
    --frames "$FRAMES" >"$LOG/bench_adhn.txt" 2>&1 || note "note: fmbench failed (see log/bench_adhn.txt)"
cat "$LOG/bench_adhn.txt"

# ---------------------------------------------------------------------------
step "6/8 peers: dlib ERT"
PEER=0
DLIB_BIN=$OUT/peer/dlib_ert
if [ "$DLIB" = 0 ]; then
    note "dlib peer: disabled (EVAL_DLIB=0)"
elif ! pkg-config --exists dlib-1 2>/dev/null || ! command -v g++ >/dev/null 2>&1; then
    note "dlib peer: skipped: libdlib-dev (pkg-config dlib-1) or g++ is not installed (apt-get install libdlib-dev g++)"
else
    mkdir -p "$OUT/peer"
    # shellcheck disable=SC2046
    if g++ -O2 -std=c++14 -DDLIB_PNG_SUPPORT -DDLIB_JPEG_SUPPORT -o "$DLIB_BIN" peers/dlib_ert.cpp \
        $(pkg-config --cflags --libs dlib-1) 2>"$LOG/dlib_build.txt"; then
        PEER=1
    else
        note "dlib peer: skipped: peers/dlib_ert.cpp did not build (log/dlib_build.txt)"
    fi
fi
if [ $PEER = 1 ]; then
    for sl in 1l 3l; do
        echo "eval: training dlib ERT on setup_$sl"
        "$DLIB_BIN" train "$OUT/setup_$sl" "$OUT/peer/dlib_$sl.dat" | tee "$LOG/dlib${sl}_train.txt"
        rm -f "$LOG/dlib${sl}_track.txt"
        while read -r v motion light seed; do
            "$DLIB_BIN" track "$OUT/peer/dlib_$sl.dat" "$OUT/${v}_first.pts" "$OUT/track_dlib${sl}_$v.csv" \
                "$OUT/$v.y4m" | sed "s/^/$v: /" | tee -a "$LOG/dlib${sl}_track.txt"
            "$BIN/fmeval" compare "$OUT/${v}_gt.csv" "$OUT/track_dlib${sl}_$v.csv" \
                --per-frame "$OUT/err_dlib${sl}_$v.csv" >"$LOG/score_dlib${sl}_$v.txt"
        done <"$OUT/videos.txt"
    done
fi

# ---------------------------------------------------------------------------
step "7/8 real video: Talking Face"
TFOK=0
if [ -d "$TF/images" ] && [ -d "$TF/points" ] && [ -d "$ICT" ] && [ -f "$TF/tf68_to_ict_barycentric.txt" ]; then
    TFOK=1
    TFA=$(cd "$TF" && pwd)
    T=$OUT/tf
    mkdir -p "$T/setup" "$T/test"
    "$BIN/fmface" import ict "$ICT" "$T/ict.fmf" --landmarks "$TFA/tf68_to_ict_barycentric.txt" \
        --silhouette 0-14 -q
    # setup: franck_{5i}, i = 0..59 (frames 0..295), expression '-'; the
    # images are linked, the .pts copied, nothing goes into the repository.
    printf '# Talking Face frames 0..295 every 5th (scripts/eval.sh)\nmodel = ../ict.fmf\n' >"$T/setup/setup.ini"
    printf 'image\texpression\tlighting\n' >"$T/setup/manifest.tsv"
    i=0
    while [ $i -lt 60 ]; do
        f=$(printf 'franck_%05d' $((5 * i)))
        ln -s "$TFA/images/$f.jpg" "$T/setup/$f.jpg"
        cp "$TFA/points/$f.pts" "$T/setup/$f.pts"
        printf '%s.jpg\t-\ttalking-face\n' "$f" >>"$T/setup/manifest.tsv"
        i=$((i + 1))
    done
    f=300
    while [ $f -le 499 ]; do
        ln -s "$TFA/images/$(printf 'franck_%05d' $f).jpg" "$T/test/"
        f=$((f + 1))
    done
    "$BIN/fmeval" pts-csv "$T/gt_300_499.csv" --frames 300-499 --start 0 "$TFA/points/franck_%05d.pts"
    echo "eval: training on Talking Face (60 frames)"
    t0=$(now)
    # shellcheck disable=SC2086
    "$BIN/fmtrain" $TRAIN_OPTS "$T/setup" "$T/model.bin" >"$LOG/train_tf.txt" 2>"$LOG/train_tf_progress.txt"
    t1=$(now)
    echo "$(elapsed "$t0" "$t1")" >"$LOG/train_tf_wall.txt"
    grep '^train:\|^fit:' "$LOG/train_tf.txt" | sed 's/^/  /'
    "$BIN/fmtrack" --model "$T/model.bin" --init-pts "$TFA/points/franck_00300.pts" "$T/test" \
        --csv "$T/track.csv" --landmarks 2>"$LOG/track_tf.txt"
    "$BIN/fmeval" compare "$T/gt_300_499.csv" "$T/track.csv" --iod 27,32 --per-frame "$OUT/err_tf_all.csv" \
        >"$LOG/score_tf_all.txt"
    "$BIN/fmeval" compare "$T/gt_300_499.csv" "$T/track.csv" --iod 27,32 --points 15-67 --exclude 31,36,66 \
        --per-frame "$OUT/err_tf_core.csv" >"$LOG/score_tf_core.txt"
    "$BIN/fmbench" "$T/model.bin" "$T/test" --pts "$TFA/points/franck_00300.pts" --frames 200 \
        >"$LOG/bench_tf.txt" 2>&1 || note "note: fmbench on Talking Face failed (see log/bench_tf.txt)"
    if [ $PEER = 1 ]; then
        "$DLIB_BIN" train "$T/setup" "$T/dlib_tf.dat" | tee "$LOG/dlib_train_tf.txt"
        # shellcheck disable=SC2046
        "$DLIB_BIN" track "$T/dlib_tf.dat" "$TFA/points/franck_00300.pts" "$T/track_dlib.csv" \
            $(ls "$T/test"/*.jpg) | tee "$LOG/dlib_track_tf.txt"
        "$BIN/fmeval" compare "$T/gt_300_499.csv" "$T/track_dlib.csv" --iod 27,32 \
            --per-frame "$OUT/err_tf_dlib_all.csv" >"$LOG/score_tf_dlib_all.txt"
        "$BIN/fmeval" compare "$T/gt_300_499.csv" "$T/track_dlib.csv" --iod 27,32 --points 15-67 \
            --exclude 31,36,66 --per-frame "$OUT/err_tf_dlib_core.csv" >"$LOG/score_tf_dlib_core.txt"
    fi
else
    note "Talking Face: skipped: $TF (images/, points/, tf68_to_ict_barycentric.txt) or $ICT is absent"
fi

# The cross-validated Talking Face benchmark (bench/bench_cv_talking.c): the
# headline. Five folds of 100 frames over 0..499, each trained on 60 frames of
# the other 400 (10 frames of margin), 3 seeds; the dlib peer on the same folds.
CVOK=0
if [ $TFOK = 1 ] && [ "${EVAL_CV:-1}" = 1 ]; then
    if [ -x "$B/bench/bench_cv_talking" ]; then
        CVOK=1
        cv_seeds=1,2,3 cv_folds=0,1,2,3,4
        [ "$QUICK" = 0 ] || { cv_seeds=1; cv_folds=0,3; }
        echo "eval: cross-validated Talking Face (folds $cv_folds, seeds $cv_seeds)"
        cv_peer=
        [ $PEER = 0 ] || cv_peer=$DLIB_BIN
        CV_TF=$TFA CV_ICT=$(cd "$ICT" && pwd) FM_BUILD=$B FM_TMP=$OUT/cv CV_TAG=eval CV_SEEDS=$cv_seeds \
            CV_FOLDS=$cv_folds CV_TRAIN_OPTS="$TRAIN_OPTS" CV_DLIB=$cv_peer "$B/bench/bench_cv_talking" \
            >"$LOG/cv_talking.txt" 2>"$LOG/cv_talking_progress.txt"
        grep 'MEAN\|^mean\|^dlib mean' "$LOG/cv_talking.txt" | sed 's/^/  /'
    else
        note "cross-validated Talking Face: skipped: $B/bench/bench_cv_talking is missing (make bench builds it)"
    fi
else
    [ $TFOK = 0 ] || note "cross-validated Talking Face: skipped (EVAL_CV=0)"
fi

# ---------------------------------------------------------------------------
step "8/8 report"
R=$OUT/report.md
UNSEEN_SP=$(echo "$UNSEEN" | tr ',' ' ')
vmean() { # name video -> mean landmark RMSE px of that run
    sed -n 's/^landmark RMSE *mean \([0-9.]*\) px.*/\1/p' "$LOG/score_$1_$2.txt"
}
vlost() { # name video -> frames fmtrack reported lost + restarts after a loss
    grep 'frames:' "$LOG/track_$1_$2.txt" 2>/dev/null | tail -1 |
        awk '{ for (i = 1; i <= NF; i++) { if ($i ~ /^lost/) l = $(i-1); if ($i == "restarts") r = $(i-1) } }
             END { print l + r }'
}
vmean_runs() { # video run... -> the mean over the runs of vmean
    v=$1
    shift
    for n in "$@"; do vmean "$n" "$v"; done | awk '{ s += $1 } END { if (NR) printf "%.2f", s / NR; else printf "-" }'
}
# Table 4 row: label, then the runs (seeds) averaged into it. Mean px per
# video (mean over the runs), the worst unseen / seen ratio per motion, lost.
t4_row() {
    label=$1
    shift
    row="| $label |"
    lost=0
    seen_talk=$(vmean_runs talk_office "$@")
    seen_free=$(vmean_runs free_office "$@")
    worst_talk=0 worst_free=0
    for light in office $UNSEEN_SP; do
        for motion in talk free; do
            v=${motion}_$light
            m=$(vmean_runs "$v" "$@")
            row="$row $m |"
            [ "$light" = office ] && continue
            l=$(for n in "$@"; do vlost "$n" "$v"; done | awk '{ s += $1 } END { print s + 0 }')
            lost=$((lost + l))
            if [ $motion = talk ]; then
                worst_talk=$(awk -v a="$worst_talk" -v m="$m" -v s="$seen_talk" 'BEGIN { r = m / s; printf "%.2f", (r > a ? r : a) }')
            else
                worst_free=$(awk -v a="$worst_free" -v m="$m" -v s="$seen_free" 'BEGIN { r = m / s; printf "%.2f", (r > a ? r : a) }')
            fi
        done
    done
    echo "$row $worst_talk | $worst_free | $lost |"
}
# the unseen talk video with the largest mean for a run
worst_video() {
    for light in $UNSEEN_SP; do echo "$(vmean "$1" "talk_$light") talk_$light"; done | sort -g | tail -1 | cut -d' ' -f2
}
plot_args() { # prefix video -> NAME=FILE list of the regressors (and dlib)
    while read -r name setup hn label; do
        [ ! -f "$OUT/err_${name}_$1.csv" ] || printf '%s=%s ' "$label" "$OUT/err_${name}_$1.csv"
    done <"$OUT/regressors.txt"
    [ $PEER = 0 ] || printf 'dlib-ERT-1l=%s dlib-ERT-3l=%s ' "$OUT/err_dlib1l_$1.csv" "$OUT/err_dlib3l_$1.csv"
}
while read -r v motion light seed; do
    # shellcheck disable=SC2046
    "$BIN/fmeval" plot "$OUT/results_frames_$v.svg" --title "Landmark RMSE per frame: $v" $(plot_args "$v")
    # shellcheck disable=SC2046
    "$BIN/fmeval" plot "$OUT/results_cdf_$v.svg" --kind cdf --title "Cumulative error: $v" $(plot_args "$v")
done <"$OUT/videos.txt"
if [ $TFOK = 1 ]; then
    dl_all= dl_core=
    [ $PEER = 0 ] || { dl_all="dlib-ERT=$OUT/err_tf_dlib_all.csv"; dl_core="dlib-ERT-core=$OUT/err_tf_dlib_core.csv"; }
    # shellcheck disable=SC2086
    "$BIN/fmeval" plot "$OUT/results_frames_tf.svg" --title "Talking Face 300-499: landmark RMSE per frame" \
        --xlabel "frame - 300" \
        "libfm-all68=$OUT/err_tf_all.csv" "libfm-core50=$OUT/err_tf_core.csv" $dl_all $dl_core
    # shellcheck disable=SC2086
    "$BIN/fmeval" plot "$OUT/results_cdf_tf.svg" --kind cdf --title "Talking Face 300-499: cumulative error" \
        "libfm-all68=$OUT/err_tf_all.csv" "libfm-core50=$OUT/err_tf_core.csv" $dl_all $dl_core
fi

train_field() { # name field: samples|seconds|mb|peak
    awk -v f="$2" '/^train:/ { for (i = 1; i <= NF; i++) { if ($i == "samples,") s = $(i-1); if ($i == "s,") t = $(i-1);
                   if ($i == "memory") p = $(i+1); if ($i == "MB" && $(i-2) == "model") m = $(i-1) } }
                   END { print (f == "samples" ? s : f == "seconds" ? t : f == "peak" ? p : m) }' "$LOG/train_$1.txt"
}
bench_field() { # file "SIMD fixed"|"scalar fixed"|"float reference" -> wall median ms
    awk -v k="$2" 'index($0, k) == 1 { for (i = 1; i <= NF; i++) if ($i == "median") { print $(i+1); exit } }' "$1"
}
cpu=$(grep -m1 'model name' /proc/cpuinfo | sed 's/.*: //')
{
    echo "# libfm evaluation report"
    echo
    echo "Made by \`make eval\` (scripts/eval.sh) on $(date -u '+%Y-%m-%d %H:%M UTC'), $cpu,"
    echo "$(nproc) cores (shared; load average at the end: $(cut -d' ' -f1-3 /proc/loadavg)), in $(($(date +%s) - start)) s."
    echo
    echo "- User: the procedural head ($USER_FROM), identity zero."
    echo "- Setups (fmsynth setup, the paper's 60-shot protocol, 640x480): \`setup_1l\` = 60 shots under"
    echo "  office lighting; \`setup_3l\` = the same 60 shots, shot i under lighting i mod 3 of $LIGHTS3"
    echo "  (20 each; same sample count as setup_1l). Backgrounds: fmsynth's defaults for setups and videos."
    echo "- Regressors (fmtrain): paper parameters T=7 P=300 K=200 F=5 beta=150 and the paper's augmentation"
    echo "  unless stated here: extra options \`${TRAIN_OPTS:-none}\`. Basic+AD180+HN (not in the paper's table):"
    echo "  all 180 shots of \`setup_3l_all\` (every shot under every lighting), --aug-rot 3 --aug-expr 1."
    echo "- Test videos (fmsynth video, $FRAMES frames, 640x480, 30 fps, gray, textured background): talk and"
    echo "  free motion under office (seen) and under each of **$UNSEEN** (no setup uses them)."
    echo "- Tracking: fmtrack --init-pts (the first frame's true landmarks), then frame to frame; the"
    echo "  scores are over all frames (lost frames included) and all 68 landmarks, RMSE per frame in px."
    echo
    if [ $CVOK = 1 ]; then
        CVS=$OUT/cv/cv_talking/eval/summary.tsv
        echo "## Headline: cross-validated Talking Face (a real face, frames not trained on)"
        echo
        echo "bench/bench_cv_talking: frames 0..499 of the FGNet Talking Face video in five folds of 100"
        echo "consecutive frames; each fold is tracked from its first frame's landmarks by a model trained on 60"
        echo "frames spread over the other 400 (none within 10 frames of the fold), with fmtrain's defaults"
        echo "(extra options \`${TRAIN_OPTS:-none}\`), seeds $cv_seeds; every frame scored (lost ones included)."
        echo "Points in the Talking Face layout: all 68, core 50 (15-67 without 31, 36, 66), jaw 0-14. Jaw by"
        echo "head yaw (the setup fit of all 500 frames' true landmarks; frame counts in brackets). Jitter: mean"
        echo "second difference on still frames (true landmarks moving < 0.25 px/frame), and the truth's own."
        echo "Moving: mean RMSE (all 68) on the other frames. dlib ERT: the peer trained on the same setups."
        echo
        echo "| tracker | fold | all 68 px | core 50 px | jaw px | < 3 px | jaw, yaw < 2 | 2-5 | > 5 deg | jitter (truth) | moving px | lost |"
        echo "|---|---|---|---|---|---|---|---|---|---|---|---|"
        awk -F'\t' 'NR > 1 { b = ($2 == "mean") ? "**" : "";
            printf "| %s | %s | %s%.3f%s | %s%.3f%s | %s%.3f%s | %.1f%% | %.2f (%d) | %.2f (%d) | %s (%d) | %s (%s) | %.3f | %d |\n",
                $1, $2, b, $3, b, b, $4, b, b, $5, b, $6, $7, $10, $8, $11,
                ($9 == "nan" ? "-" : sprintf("%.2f", $9)), $12,
                ($13 == "nan" ? "-" : sprintf("%.3f", $13)), ($14 == "nan" ? "-" : sprintf("%.3f", $14)), $16, $17 }' "$CVS"
        echo
        echo "Targets (issue 12, mean over folds and seeds): all 68 <= 2.7 px, core 50 <= 1.9 px, jaw <= 4.0 px,"
        echo "jaw at |yaw| > 5 deg <= 1.5 x the jaw at |yaw| < 2 deg, jitter <= 2 x the truth's, libfm at or below"
        echo "dlib on all 68 and core 50. $(grep '^fmtrain' "$LOG/cv_talking.txt")."
        echo
    fi
    echo "## Table 4: lighting robustness (every unseen lighting)"
    echo
    echo "Mean landmark RMSE (px, all 68 points, every frame) of talk and free motion under the seen"
    echo "office lighting and under each unseen preset ($UNSEEN); worst / seen: the largest ratio of an"
    echo "unseen preset's mean to office's, per motion (the headline: the worst preset, not the mildest);"
    echo "lost: frames fmtrack reported lost plus restarts after a loss, summed over the unseen videos."
    echo "Basic: setup_1l, --no-hist-norm; +AD: setup_3l (three lightings); +HN: histogram normalization"
    echo "(fmtrain's default); +RL: fmtrain's relighting of the setup shots (default --relight"
    echo "${RELIGHT:-as fmtrain}; the paper's rows --relight 0); +RL rows: the mean over seeds $SEEDS"
    echo "(one row per seed in Table 3)."
    echo
    hdr="| regressor |"
    sep="|---|"
    for light in office $UNSEEN_SP; do
        hdr="$hdr talk $light | free $light |"
        sep="$sep---|---|"
    done
    echo "$hdr worst / seen, talk | worst / seen, free | lost (unseen) |"
    echo "$sep---|---|---|"
    while read -r name setup hn label; do
        case $name in rl*) continue ;; esac
        t4_row "$label" "$name"
    done <"$OUT/regressors.txt"
    rl1=$(awk '$1 ~ /^rl1l_/ { printf "%s ", $1 }' "$OUT/regressors.txt")
    rl3=$(awk '$1 ~ /^rl3l_/ { printf "%s ", $1 }' "$OUT/regressors.txt")
    # shellcheck disable=SC2086
    [ -z "$rl1" ] || t4_row "Basic+HN+RL (setup_1l, mean of seeds $SEEDS)" $rl1
    # shellcheck disable=SC2086
    [ -z "$rl3" ] || t4_row "Basic+AD+HN+RL (setup_3l, mean of seeds $SEEDS)" $rl3
    # shellcheck disable=SC2086
    [ -z "$ROOM_RUNS" ] || t4_row "Basic+HN+RL, room-calibrated (setup_1l; each clip by the model calibrated on the other motion's clip; mean of seeds $SEEDS)" $ROOM_RUNS
    echo
    echo "Targets (issue 13): trained on office only plus relighting, every unseen preset at most 1.5 x"
    echo "the seen error on talk and on free motion and no frame lost; with the three-lighting setup 1.2 x."
    if [ -n "$rl1" ]; then
        # shellcheck disable=SC2086
        set -- $(t4_row x $rl1 | awk -F'|' '{ print $(NF-3), $(NF-2), $(NF-1) }')
        echo "Basic+HN+RL: worst / seen $1 (talk), $2 (free), lost $3: $(awk -v a="$1" -v b="$2" -v l="$3" 'BEGIN { print (a <= 1.5 && b <= 1.5 && l == 0) ? "met" : "not met" }')."
    fi
    if [ -n "$ROOM_RUNS" ]; then
        # shellcheck disable=SC2086
        set -- $(t4_row x $ROOM_RUNS | awk -F'|' '{ print $(NF-3), $(NF-2), $(NF-1) }')
        echo "Basic+HN+RL, room-calibrated (an adaptation to the room with an unlabelled clip): worst / seen $1 (talk), $2 (free), lost $3: $(awk -v a="$1" -v b="$2" -v l="$3" 'BEGIN { print (a <= 1.5 && b <= 1.5 && l == 0) ? "met" : "not met" }')."
    fi
    if [ -n "$rl3" ]; then
        # shellcheck disable=SC2086
        set -- $(t4_row x $rl3 | awk -F'|' '{ print $(NF-3), $(NF-2), $(NF-1) }')
        echo "Basic+AD+HN+RL: worst / seen $1 (talk), $2 (free), lost $3: $(awk -v a="$1" -v b="$2" -v l="$3" 'BEGIN { print (a <= 1.2 && b <= 1.2 && l == 0) ? "met" : "not met" }')."
    fi
    echo
    echo "The paper's Table 4 columns on each regressor's worst unseen talk video: share of frames with"
    echo "landmark RMSE under 3.5 / 5 / 6.5 / 8 px and the mean."
    echo
    echo "| regressor | worst unseen talk | < 3.5 px | < 5 px | < 6.5 px | < 8 px | mean px |"
    echo "|---|---|---|---|---|---|---|"
    while read -r name setup hn label; do
        wv=$(worst_video "$name")
        score "$wv" "$OUT/track_${name}_$wv.csv" "$label | $wv" --thresholds 3.5,5,6.5,8 --brief
    done <"$OUT/regressors.txt"
    if [ $PEER = 1 ]; then
        for sl in 1l 3l; do
            wv=$(worst_video "dlib$sl")
            score "$wv" "$OUT/track_dlib${sl}_$wv.csv" "dlib ERT (setup_$sl) | $wv" --thresholds 3.5,5,6.5,8 --brief
        done
    fi
    echo
    for light in $UNSEEN_SP; do
        echo "![error per frame](results_frames_talk_$light.svg) ![cumulative error](results_cdf_talk_$light.svg)"
        echo
    done
    echo "## Table 3: accuracy on fmsynth test videos"
    echo
    echo "Share of frames under 2/3/4/5/6.5/8 px, mean RMSE, mean RMSE / inter-ocular distance (36-45),"
    echo "expression-coefficient MAE, rotation error (deg), translation error (cm), jitter (px/frame^2 on"
    echo "still segments). dlib gives landmarks only (no coefficients or pose)."
    echo
    echo "| video / regressor | < 2 | < 3 | < 4 | < 5 | < 6.5 | < 8 | mean px | mean IOD | expr MAE | rot deg | trans cm | jitter |"
    echo "|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    while read -r v motion light seed; do
        while read -r name setup hn label; do
            score "$v" "$OUT/track_${name}_$v.csv" "$v: $label"
        done <"$OUT/regressors.txt"
        if [ $PEER = 1 ]; then
            score "$v" "$OUT/track_dlib1l_$v.csv" "$v: dlib ERT (setup_1l)"
            score "$v" "$OUT/track_dlib3l_$v.csv" "$v: dlib ERT (setup_3l)"
        fi
    done <"$OUT/videos.txt"
    echo
    while read -r v motion light seed; do
        echo "![error per frame](results_frames_$v.svg) ![cumulative error](results_cdf_$v.svg)"
        echo
    done <"$OUT/videos.txt"
    echo "Tracker losses (fmtrack's summary per run):"
    echo
    for f in "$LOG"/track_*.txt; do
        s=$(grep 'frames:' "$f" | tail -1 | sed 's/^fmtrack: //')
        [ -z "$s" ] || echo "- $(basename "$f" .txt | sed 's/^track_//'): $s"
    done
    echo
    echo "## Table 2: time and memory"
    echo
    echo "Training: wall time of the fmtrain run (fitting included) and fmtrain's own training time; per-frame"
    echo "time: fmbench, SIMD fixed point, wall median on talk_office (one thread); memory: model.bin bytes and"
    echo "the loaded fm_model's bytes (fmbench), tracker state bytes."
    echo
    echo "| | training wall s (fmtrain's figure) | samples | peak MB | per-frame ms (median) | model.bin bytes | fm_model bytes | tracker state bytes |"
    echo "|---|---|---|---|---|---|---|---|"
    mem=$(sed -n 's/^model: .* (memory \([0-9]*\)).*/\1/p' "$LOG/bench_adhn.txt")
    state=$(sed -n 's/^tracker state: \([0-9]*\) bytes.*/\1/p' "$LOG/bench_adhn.txt")
    while read -r name setup hn label; do
        if [ "$name" = adhn ]; then
            ms=$(bench_field "$LOG/bench_adhn.txt" "SIMD fixed") m=$mem s=$state
        else
            ms="(as AD+HN)" m="(same sizes)" s=
        fi
        echo "| $label | $(cat "$LOG/train_${name}_wall.txt") ($(train_field "$name" seconds)) | $(train_field "$name" samples) | $(train_field "$name" peak) | $ms | $(wc -c <"$OUT/model_$name.bin") | $m | $s |"
    done <"$OUT/regressors.txt"
    if [ $PEER = 1 ]; then
        for sl in 1l 3l; do
            dl_t=$(sed -n 's/.*train \([0-9.]*\) s.*/\1/p' "$LOG/dlib${sl}_train.txt")
            dl_b=$(sed -n 's/.*model \([0-9]*\) bytes.*/\1/p' "$LOG/dlib${sl}_train.txt")
            dl_ms=$(sed -n "s/^talk_office: .*median \([0-9.]*\) ms.*/\1/p" "$LOG/dlib${sl}_track.txt")
            echo "| dlib ERT (setup_$sl) | $dl_t | $((60 * 11 * ${DLIB_ERT_OVERSAMPLING:-2})) | - | $dl_ms | - | $dl_b (serialized) | - |"
        done
    fi
    echo
    echo "fmbench on Basic+AD+HN (talk_office, one thread, in-process; wall and thread-CPU times):"
    echo
    echo '```'
    cat "$LOG/bench_adhn.txt"
    echo '```'
    echo
    if [ $TFOK = 1 ]; then
        echo "## Real video: Talking Face (frames 300-499, 720x576)"
        echo
        echo "ICT FaceKit imported with the Talking Face barycentric map (silhouette 0-14); setup = frames"
        echo "0..295 every 5th with their landmarks, expression '-'; fmtrain; fmtrack frames 300..499 in order"
        echo "from frame 300's landmarks. RMSE per frame over all 68 points and over the 50 core points"
        echo "(15-67 without 31, 36, 66); IOD = outer eye corners 27-32. Targets (issue 6): core <= 2.0 px,"
        echo "all 68 <= 2.7 px."
        echo
        echo "| tracker, points | < 2 | < 3 | < 4 | < 5 | < 6.5 | < 8 | mean px | mean IOD | expr MAE | rot deg | trans cm | jitter |"
        echo "|---|---|---|---|---|---|---|---|---|---|---|---|---|"
        "$BIN/fmeval" compare "$T/gt_300_499.csv" "$T/track.csv" --iod 27,32 --format markdown --label "libfm, all 68" | sed 's/nan/-/g'
        "$BIN/fmeval" compare "$T/gt_300_499.csv" "$T/track.csv" --iod 27,32 --points 15-67 --exclude 31,36,66 --format markdown --label "libfm, core 50" | sed 's/nan/-/g'
        if [ $PEER = 1 ]; then
            "$BIN/fmeval" compare "$T/gt_300_499.csv" "$T/track_dlib.csv" --iod 27,32 --format markdown --label "dlib ERT, all 68" | sed 's/nan/-/g'
            "$BIN/fmeval" compare "$T/gt_300_499.csv" "$T/track_dlib.csv" --iod 27,32 --points 15-67 --exclude 31,36,66 --format markdown --label "dlib ERT, core 50" | sed 's/nan/-/g'
        fi
        echo
        m_all=$(sed -n 's/^landmark RMSE *mean \([0-9.]*\) px.*/\1/p' "$LOG/score_tf_all.txt")
        m_core=$(sed -n 's/^landmark RMSE *mean \([0-9.]*\) px.*/\1/p' "$LOG/score_tf_core.txt")
        verdict() { awk -v m="$1" -v t="$2" 'BEGIN { print (m <= t) ? "met" : "not met" }'; }
        echo "Targets: core 50 mean $m_core px (target <= 2.0: $(verdict "$m_core" 2.0)); all 68 mean $m_all px"
        echo "(target <= 2.7: $(verdict "$m_all" 2.7))."
        echo
        echo "(expr, rot, trans: no ground truth on real video.) Training: $(cat "$LOG/train_tf_wall.txt") s wall;"
        echo "$(grep '^fit:' "$LOG/train_tf.txt" | head -1); $(grep '^train:' "$LOG/train_tf.txt" | head -1 | sed 's/^train: //')."
        echo "Tracking: $(grep 'frames:' "$LOG/track_tf.txt" | tail -1 | sed 's/^fmtrack: //')"
        echo
        echo '```'
        cat "$LOG/bench_tf.txt"
        [ $PEER = 0 ] || { cat "$LOG/dlib_train_tf.txt"; cat "$LOG/dlib_track_tf.txt"; }
        echo '```'
        echo
        echo "![error per frame](results_frames_tf.svg) ![cumulative error](results_cdf_tf.svg)"
        echo
    fi
    echo "## Peers and skipped parts"
    echo
    if [ $PEER = 1 ]; then
        echo "dlib ERT (peers/dlib_ert.cpp, libdlib-dev $(pkg-config --modversion dlib-1)): shape_predictor_trainer, cascade"
        echo "${DLIB_ERT_CASCADE:-10}, ${DLIB_ERT_TREES:-100} trees of depth 4 per level (dlib's default 500 overfits 60 images: see"
        echo "docs/results.md), nu 0.1, feature pool 400, trained on setup_1l and on setup_3l; each setup image"
        echo "with its landmarks' box plus 10 boxes shifted/scaled by up to 10% (oversampling 2), so that it can"
        echo "track from the previous frame's box; tracked the same way as fmtrack (box of the previous frame's"
        echo "landmarks, the first from the true landmarks). dlib outputs integer pixel positions (about 0.3 px"
        echo "RMS of rounding). Time per frame: the shape_predictor call only, one thread."
        echo
    fi
    if [ -s "$notes" ]; then
        sed 's/^/- /' "$notes"
        echo
    fi
    echo "Logs of every step: \`log/\`. Training error per stage, Basic+AD+HN: $(grep 'error per stage' "$LOG/train_adhn.txt" | sed 's/.*: //') px."
} >"$R"
echo
echo "eval: done in $(($(date +%s) - start)) s: $R"

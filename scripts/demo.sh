#!/bin/sh
# scripts/demo.sh - `make demo`: the whole libfm chain on a user made by the
# project itself, in a couple of minutes:
#   1. fmface synth      the procedural user (a head with ARKit-named blendshapes)
#   2. fmsynth setup     the user's setup shots (the paper's 60-image protocol)
#   3. fmtrain           fit the user's blendshapes, train the regressor -> model.bin
#   4. fmsynth video     a test performance the trainer never saw, with ground truth
#   5. fmtrack           track it: CSV + JSONL, overlay and avatar videos, snapshots
#   6. fmeval compare    the accuracy summary against the ground truth
# Everything goes to $DEMO_OUT (default $FM_BUILD/demo). Optional:
#   DEMO_FRAMES=300      test video length
#   DEMO_LIGHTING=office  setup lightings; office,outdoor,dim is the paper's
#                        multi-lighting setup (§3), 3x the shots and a longer training
#   DEMO_FACECAP=DIR     a Face Cap OBJ folder (e.g. ../shared/data/facecap): also
#                        drive the Face Cap head as the avatar ("model by Face Cap")
set -eu

B=${FM_BUILD:-build}
BIN=$B/bin
OUT=${DEMO_OUT:-$B/demo}
FRAMES=${DEMO_FRAMES:-300}
LIGHTING=${DEMO_LIGHTING:-office}
SEED=${DEMO_SEED:-7}

for t in fmface fmsynth fmtrain fmtrack fmeval; do
    if [ ! -x "$BIN/$t" ]; then
        echo "demo: $BIN/$t is missing: run make first" >&2
        exit 1
    fi
done

rm -rf "$OUT"
mkdir -p "$OUT"
start=$(date +%s)
step() {
    echo
    echo "== demo: $*"
}

step "1/6 the procedural user"
"$BIN/fmface" synth "$OUT/user.fmf" --seed "$SEED"

step "2/6 setup shots ($LIGHTING)"
"$BIN/fmsynth" setup --model "$OUT/user.fmf" --out "$OUT/setup" --lighting "$LIGHTING" \
    --seed "$SEED" --identity zero

step "3/6 training"
"$BIN/fmtrain" "$OUT/setup" "$OUT/model.bin"

step "4/6 a test video ($FRAMES frames, unseen performance)"
"$BIN/fmsynth" video --model "$OUT/user.fmf" --out "$OUT/test.y4m" --gt "$OUT/test_gt.csv" \
    --frames "$FRAMES" --seed $((SEED + 100)) --identity zero

# The first frame's landmarks, from the ground truth, start the tracker (the
# runtime has no face detector; a real user gives --init-box or labels one frame).
awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) col[$i] = i; next }
         NR == 2 { n = 0; while (("x" n) in col) n++
                   print "version: 1"; print "n_points: " n; print "{"
                   for (k = 0; k < n; k++) print $(col["x" k]), $(col["y" k])
                   print "}"; exit }' "$OUT/test_gt.csv" >"$OUT/first.pts"

AVATAR=$OUT/user.fmf
if [ -n "${DEMO_FACECAP:-}" ] && [ -d "$DEMO_FACECAP" ]; then
    "$BIN/fmface" import obj "$DEMO_FACECAP" "$OUT/facecap.fmf" -q
    AVATAR=$OUT/facecap.fmf
    echo "demo: avatar: Face Cap head (model by Face Cap)"
fi

step "5/6 tracking"
"$BIN/fmtrack" --model "$OUT/model.bin" --init-pts "$OUT/first.pts" "$OUT/test.y4m" \
    --csv "$OUT/track.csv" --landmarks --jsonl "$OUT/track.jsonl" \
    --face "$OUT/user.fmf" --overlay "$OUT/overlay.y4m" \
    --avatar-model "$AVATAR" --avatar "$OUT/avatar.y4m" --progress
"$BIN/fmtrack" --model "$OUT/model.bin" --init-pts "$OUT/first.pts" "$OUT/test.y4m" \
    --face "$OUT/user.fmf" --avatar-model "$AVATAR" \
    --overlay "$OUT/side_by_side.y4m" --avatar "$OUT/side_by_side.y4m" \
    --snapshot "$OUT/snapshots" --snapshot-every 50 --quiet

step "6/6 accuracy against the ground truth"
"$BIN/fmeval" compare "$OUT/test_gt.csv" "$OUT/track.csv" | tee "$OUT/accuracy.txt"

end=$(date +%s)
echo
echo "demo: done in $((end - start)) s. In $OUT:"
echo "  model.bin                   the trained model ($(wc -c <"$OUT/model.bin") bytes)"
echo "  track.csv, track.jsonl      the tracked motion per frame"
echo "  overlay.y4m, avatar.y4m     the tracked mesh on the video; the avatar it drives"
echo "  side_by_side.y4m            both at once; snapshots/*.png every 50 frames"
echo "  accuracy.txt                the numbers above"
echo "  play: mpv $OUT/side_by_side.y4m  (or ffmpeg -i ... demo.mp4)"

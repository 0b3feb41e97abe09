# The data steps of the GCBC recipe, shared by scripts/make-models.sh (the shipped models) and
# the scripts/exp candidates; sourced from the repository root once BELT is set. Finished steps
# are skipped and interrupted ones resumed, as make-models.sh's header says.
#
# Its settings, each from the environment when set there (make-models.sh's header):
MINUTES=${MINUTES:-900}
ROUNDS=${ROUNDS:-2}
CORRECTIONS=${CORRECTIONS:-20000}
PLAY_ARGS=${PLAY_ARGS:-}
NOISE_SCALE=${NOISE_SCALE:-0.25}
# Where the play data is recorded, and extra flags for every `belt train` (e.g. "--steps 200"
# for make-models.sh's SMALL preset).
PLAY=${PLAY:-out/play}
TRAIN_ARGS=${TRAIN_ARGS:-}

# corrective_data CONFIG DIR: play data in $PLAY (MINUTES simulated minutes, with the extra
# `belt play` flags PLAY_ARGS) unless it is recorded; a GCBC round 0 on it with the training
# configuration CONFIG (DIR/train-gcbc-r0); then ROUNDS corrective rounds of CORRECTIONS
# episodes, DIR/corrections-r from the GCBC trained on everything before it
# (DIR/train-gcbc-r<r-1>). Sets $data to the pooled folders and $gcbc to
# DIR/train-gcbc-r<ROUNDS>, the last round's GCBC on $data, which the caller trains.
corrective_data() {
  local cfg=$1 dir=$2 r prev
  if [ ! -f "$PLAY/play.json" ]; then
    # shellcheck disable=SC2086 # PLAY_ARGS is a list of flags
    "$BELT" play --minutes "$MINUTES" --seed 0 $PLAY_ARGS --out "$PLAY"
  fi
  data=$PLAY
  for r in $(seq 1 "$ROUNDS"); do
    prev=$dir/train-gcbc-r$((r - 1))
    # shellcheck disable=SC2086 # TRAIN_ARGS is a list of flags
    "$BELT" train policy --arch gcbc --config "$cfg" --data "$data" --out "$prev" --seed 0 $TRAIN_ARGS
    # A folder without play.json is an interrupted run: the same command resumes it from its
    # partial/ batches (crates/eval/src/resume.rs), so it is not deleted. If the settings or
    # the build changed since, belt refuses it, naming what differs: remove the folder then.
    [ -f "$dir/corrections-$r/play.json" ] ||
      "$BELT" corrections --policy "$prev/policy" --episodes "$CORRECTIONS" --seed "$r" --out "$dir/corrections-$r"
    data="$data,$dir/corrections-$r"
  done
  gcbc=$dir/train-gcbc-r$ROUNDS
}

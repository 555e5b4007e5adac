#!/usr/bin/env bash
# The long run of the object-resolution model (config/train_cpu_object.yaml; docs/training.md), in
# progress: not yet the shipped weights. Both twins (temporal rnn and single-frame) train side by
# side, one thread each, equal budgets. Each stage resumes from its last checkpoint when run again,
# so a session that ends mid-run continues where it stopped:
#   STAGE=A bash scripts/train_object.sh   # the object branch, temporal block and heads alone (no encoder)
#   STAGE=D bash scripts/train_object.sh   # the encoder and decoders alone (depth, labels), one run for both twins
#   STAGE=B bash scripts/train_object.sh   # everything jointly, from stage A's pose and stage D's dense weights
#   STAGE=H ... BC bash scripts/train_object.sh  # continuations of the shipped twins, one line each in
#                                              # `continuation` below (docs/training.md has each one's result)
# Checkpoints and logs go to out/runs/ (ignored by git). Hours on two cores. Where out/runs/ is lost
# (a new machine), stage A starts from the shipped weights, which are this model (its recipe so far:
# scripts/train_shipped.sh), never from scratch.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source scripts/bootstrap.sh
# this checkout's code, also where the venv's editable install points at another one (a frozen worktree)
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
source scripts/synth_once.sh
data=out/data runs=out/runs
STAGE="${STAGE:-A}"
# Each stage and the newest training scenes it reads (each merged set holds the ones before it):
# 0 the default scenes (seed 11), 1 the harder ones alone (seed 31), 2 both (train_mix), 3 + seeds
# 41 and 51 (train_mix2), 4 + seeds 61 and 71 (train_mix3), 5 + seeds 81 and 91 (train_mix4),
# 6 + seeds 101 and 111 (train_mix5), 7 + seeds 121 and 131 (train_mix6), 8 + seeds 141 and 151
# (train_mix7), 9 + seeds 161 and 171 (train_mix8). AE and AF read one new batch alone (seeds 161
# and 171 as train_new9; 181 and 191 as train_new10), AG both and seeds 201 and 211 (train_new11),
# AH those and seeds 221 and 231 (train_new12), as AI and AL to AN: no other training set is made for them.
# AO reads those and seeds 241 and 251 (train_new13), as AP to BE.
declare -A scenes=([A]=0 [B]=0 [D]=0 [H]=1 [M]=1 [N]=2 [O]=2 [P]=2 [Q]=2 [R]=2 [S]=2 [T]=3 [V]=4
                   [W]=5 [X]=5 [Y]=5 [Z]=5 [Z2]=5 [Z3]=5 [AA]=6 [AB]=7 [AC]=8 [AD]=9 [AE]=9 [AF]=10 [AG]=11 [AH]=12 [AI]=12 [AL]=12 [AM]=12 [AN]=12 [AO]=13 [AP]=13 [AQ]=13 [AR]=13 [AS]=13 [AT]=13 [AU]=13 [AW]=13 [AY]=13 [AZ]=13 [BA]=13 [BB]=13 [BC]=13 [BE]=13)
if [ -z "${scenes[$STAGE]:-}" ]; then
  echo "train_object.sh: unknown STAGE=$STAGE (one of $(printf '%s\n' "${!scenes[@]}" | sort -V | paste -sd' '))" >&2
  exit 2
fi
level=${scenes[$STAGE]}
# the scene_batch lines (SEED HARD_SEED MERGED [BASE...], ";" between them) of those stages
declare -A newest=([AE]="161 171 train_new9" [AF]="181 191 train_new10")
newest[AG]="${newest[AE]}; ${newest[AF]}; 201 211 train_new11 train_new9 train_new10"
newest[AH]="${newest[AG]}; 221 231 train_new12 train_new11"
newest[AI]="${newest[AH]}"
newest[AL]="${newest[AH]}"
newest[AM]="${newest[AH]}"
newest[AN]="${newest[AH]}"
newest[AO]="${newest[AH]}; 241 251 train_new13 train_new12"
newest[AP]="${newest[AO]}"
newest[AQ]="${newest[AO]}"
newest[AR]="${newest[AO]}"
newest[AS]="${newest[AO]}"
newest[AT]="${newest[AO]}"
newest[AU]="${newest[AO]}"
newest[AW]="${newest[AO]}"
newest[AY]="${newest[AO]}"
newest[AZ]="${newest[AO]}"
newest[BA]="${newest[AO]}"
newest[BB]="${newest[AO]}"
newest[BC]="${newest[AO]}"
newest[BE]="${newest[AO]}"
newest_only=false; [ -n "${newest[$STAGE]:-}" ] && newest_only=true
# does this stage read the training scenes of level $1 (or a set that holds them)?
needs() { [ "$level" -ge "$1" ] && ! $newest_only; }
mkdir -p $runs
# bf16 autocast only where the CPU computes bf16 in hardware (AVX-512 BF16, AMX); elsewhere it is
# emulated and 15x slower than float32 (docs/training.md, "bf16 autocast"). A resumed run keeps its own.
bf16=$(python -c "from videopose_ros.backends.choice import has_bf16_hardware as h; print(str(h()).lower())")
# data: training scenes (seed 11; not needed by the stages on the harder scenes alone), validation for
# choosing (seed 12), held-out tests (seeds 13, 14)
[ "$level" = 1 ] || $newest_only || synth_once $data/train_obj --sequences 400 --frames 30 --seed 11 --width 320 --height 240
synth_once $data/val_obj --sequences 4 --frames 60 --seed 12
synth_once $data/test13 --sequences 6 --frames 60 --seed 13
synth_once $data/test14 --sequences 6 --frames 60 --seed 14
# the harder scenes of STAGE=H: training (seed 31), validation (seed 32), held-out tests (33, 34)
hard="--occluders --motion-blur --exposure-changes --noise 4"
needs 1 && synth_once $data/train_hard --sequences 400 --frames 30 --seed 31 --width 320 --height 240 $hard
if [ "$level" -ge 1 ]; then
  synth_once $data/val_hard --sequences 4 --frames 60 --seed 32 $hard
  synth_once $data/test_hard33 --sequences 6 --frames 60 --seed 33 $hard
  synth_once $data/test_hard34 --sequences 6 --frames 60 --seed 34 $hard
fi
needs 2 && { [ -d $data/train_mix ] || videopose merge $data/train_mix $data/train_obj $data/train_hard; }
if needs 3; then
  synth_once $data/train_more --sequences 400 --frames 30 --seed 41 --width 320 --height 240
  synth_once $data/train_hard_more --sequences 400 --frames 30 --seed 51 --width 320 --height 240 $hard
  [ -d $data/train_mix2 ] || videopose merge $data/train_mix2 $data/train_obj $data/train_hard $data/train_more $data/train_hard_more
fi
if needs 4; then
  synth_once $data/train_more61 --sequences 400 --frames 30 --seed 61 --width 320 --height 240
  synth_once $data/train_hard71 --sequences 400 --frames 30 --seed 71 --width 320 --height 240 $hard
  [ -d $data/train_mix3 ] || videopose merge $data/train_mix3 $data/train_obj $data/train_hard $data/train_more $data/train_hard_more \
    $data/train_more61 $data/train_hard71
fi
needs 5 && scene_batch $data 81 91 train_mix4 train_mix3
needs 6 && scene_batch $data 101 111 train_mix5 train_mix4
needs 7 && scene_batch $data 121 131 train_mix6 train_mix5
needs 8 && scene_batch $data 141 151 train_mix7 train_mix6
needs 9 && scene_batch $data 161 171 train_mix8 train_mix7
if $newest_only; then
  IFS=";" read -ra lines <<< "${newest[$STAGE]}"
  for line in "${lines[@]}"; do
    read -ra batch <<< "$line"
    scene_batch $data "${batch[@]}"
  done
fi
if [ "$level" -ge 1 ] && [ "$STAGE" != H ]; then
  # STAGE=M and later were chosen on more validation sequences than seeds 12 and 32 have: seeds 15 and 35
  synth_once $data/val15 --sequences 8 --frames 60 --seed 15
  synth_once $data/val35 --sequences 8 --frames 60 --seed 35 $hard
fi
if [ "$level" -ge 11 ]; then
  # STAGE=AG and later are chosen on 32 validation sequences more (docs/results/stage_ag/decision_rule.md)
  synth_once $data/val16 --sequences 16 --frames 60 --seed 16
  synth_once $data/val36 --sequences 16 --frames 60 --seed 36 $hard
fi
if [ "$level" -ge 12 ]; then
  # and the temporal twin's guard since AL: a pushed object in each sequence (docs/results/stage_aj/)
  synth_once $data/val17m --sequences 8 --frames 60 --seed 17 --moving-object
  # since AW a passing candidate must also hold on two sets no choice had used before (stage AV's
  # selection-bias probe: docs/results/stage_av/selection_bias.md; scripts/choose_stage.py FRESH)
  synth_once $data/val18 --sequences 16 --frames 60 --seed 18
  synth_once $data/val38 --sequences 16 --frames 60 --seed 38 $hard
  # stage BD's confirmation of one candidate, chosen before these were made (docs/results/stage_bd/)
  synth_once $data/val19 --sequences 16 --frames 60 --seed 19
  synth_once $data/val39 --sequences 16 --frames 60 --seed 39 $hard
fi
if [ "$STAGE" = D ]; then
  # The per-pixel outputs alone, on single frames (the pose terms weigh 0), both cores, warm-started
  # from the shipped single-frame weights; its encoder and decoders then go to both twins, so the
  # label head (the proposals) and the depth the memory warp uses are the same for both.
  out=$runs/objD
  if [ -f $out/last.pt ]; then
    exec videopose train --resume $out/last.pt --out $out --quiet >> $out.out 2>&1
  fi
  exec videopose train --out $out --quiet --config config/train_cpu_object.yaml model.temporal=none \
    schedule.threads=2 schedule.bf16=$bf16 schedule.dense=true schedule.size_prior=false \
    schedule.init_from=videopose_ros/weights/videopose_cpu_single.pt schedule.keep_every=500 \
    schedule.clips_per_epoch=4000 clip.clip_length=1 clip.max_step=1 \
    loss.rotation_points=0 loss.log_tz=0 loss.center=0 >> $out.out 2>&1
fi
shipped_twin() {  # $1: temporal | single
  if [ "$1" = single ]; then echo videopose_ros/weights/videopose_cpu_single.pt; else echo videopose_ros/weights/videopose_cpu.pt; fi
}
# A continuation (stages H-BC) for one twin ($1: temporal | single): sets where it writes (out), its
# scenes (train), rate (lr), feature dropout, start (init: the shipped twin unless `from RUN` finds
# that run's last checkpoint) and extra overrides (extra).
continuation() {
  local kind=$1 anneal="schedule.lr_decay=0.6 schedule.lr_decay_every=1 schedule.lr_floor=1.0e-6"
  local memory_dropout=0; [ "$kind" = temporal ] && memory_dropout=0.3
  # since AL: clips of 16 consecutive frames, 8 a step (AL and AM: 2); the temporal twin with the Tz
  # prior (model.tz_prior: the track's previous depth moved by the camera motion), its gate at its own rate
  local clips16="clip.clip_length=16 clip.max_step=1 schedule.batch_size=8 schedule.clips_per_epoch=1600"
  local prior=""; [ "$kind" = temporal ] && prior="model.tz_prior=true schedule.gate_lr=5.0e-3"
  from() { [ -f "$runs/$1_$kind/last.pt" ] && init=$runs/$1_$kind/last.pt; true; }
  train=$data/train_mix dropout=0 extra=""
  init=$(shipped_twin "$kind")
  case $STAGE in
    # stage A again on scenes with what single frames get wrong (occluders, blur, exposure, noise)
    H) out=hardA train=$data/train_hard lr=3.0e-4 ;;
    # as H at the shipped run's decayed rate, the temporal twin with feature dropout (the memory objective)
    M) out=memM train=$data/train_hard lr=1.1e-4 dropout=$memory_dropout ;;
    # as M on the default and the harder scenes merged (seeds 11 and 31)
    N) out=mixN lr=1.1e-4 dropout=$memory_dropout; from memM ;;
    # as N at the rate N ended on, both twins without feature dropout
    O) out=mixO lr=7.0e-5; from mixN ;;
    # as O, the rate annealed from 5e-5 (x 0.6 each epoch of 200 steps) over 1,000 steps
    P) out=mixP lr=5.0e-5 extra="$anneal schedule.max_steps=1000"; from mixO ;;
    # as P, from P's twins, the training boxes grown by 0-12 % (centred on roi_growth 0.06)
    Q) out=mixQ lr=5.0e-5 extra="$anneal schedule.max_steps=1000 clip.box_growth=0.12"; from mixP ;;
    # both twins from the shipped single-frame model, the temporal one grafted on it (memory inputs at
    # zero: model/checkpoint.py warm_start), so whatever it gains is the memory's
    R) out=graftR lr=7.0e-5 extra="$anneal schedule.max_steps=1000" init=videopose_ros/weights/videopose_cpu_single.pt ;;
    # as P, from P's twins, on clips of 8 frames (4 a step: the same frames per step)
    S) out=mixS lr=5.0e-5; from mixP
       extra="$anneal schedule.max_steps=1000 clip.clip_length=8 clip.max_step=3 schedule.batch_size=4 schedule.clips_per_epoch=800" ;;
    # as P, from P's twins, on twice the scenes (800 more: seeds 41 and 51), annealed over 2,000 steps
    T) out=mixT train=$data/train_mix2 lr=5.0e-5 extra="$anneal schedule.max_steps=2000 schedule.clips_per_epoch=3200"; from mixP ;;
    # as T, from T's twins, on 800 scenes more again (seeds 61 and 71: 2,400 in all), annealed over
    # 1,000 steps as P (stage U, the same over 2,000 steps, was not run: docs/training.md)
    V) out=mixV train=$data/train_mix3 lr=5.0e-5 extra="$anneal schedule.max_steps=1000"; from mixT ;;
    # as V, from V's twins, on 800 scenes more again (seeds 81 and 91: 3,200 in all)
    W) out=mixW train=$data/train_mix4 lr=5.0e-5 extra="$anneal schedule.max_steps=1000"; from mixV ;;
    # as W, from W's twins, on W's scenes, the Tz term weighted 0.5 instead of 0.2 (translation,
    # mostly Tz, is now the larger part of the ADD-S error: docs/training.md, stage X)
    X) out=tzX train=$data/train_mix4 lr=5.0e-5 extra="$anneal schedule.max_steps=1000 loss.log_tz=0.5"; from mixW ;;
    # as W (the Tz term back at 0.2), from X's twins: what 1,000 more steps of the same give
    Y) out=mixY train=$data/train_mix4 lr=5.0e-5 extra="$anneal schedule.max_steps=1000"; from tzX ;;
    # as Y, from Y's twins, with another schedule.seed: W, X and Y, all seed 0 on the same scenes,
    # drew the same 8,000 clips (key frames, steps, augmentation); seed 1 draws new ones
    Z) out=seedZ train=$data/train_mix4 lr=5.0e-5 extra="$anneal schedule.max_steps=1000 schedule.seed=1"; from mixY ;;
    # as Z, from Z's twins, with schedule.seed 2: 8,000 clips more that no stage drew
    Z2) out=seedZ2 train=$data/train_mix4 lr=5.0e-5 extra="$anneal schedule.max_steps=1000 schedule.seed=2"; from seedZ ;;
    # as Z2, from Z2's twins, with schedule.seed 3
    Z3) out=seedZ3 train=$data/train_mix4 lr=5.0e-5 extra="$anneal schedule.max_steps=1000 schedule.seed=3"; from seedZ2 ;;
    # as Z3, from Z3's twins, on 800 scenes more (seeds 101 and 111: 4,000 in all), schedule.seed 4
    AA) out=sceneAA train=$data/train_mix5 lr=5.0e-5 extra="$anneal schedule.max_steps=1000 schedule.seed=4"; from seedZ3 ;;
    # as AA, from AA's twins, on 800 scenes more (seeds 121 and 131: 4,800 in all), schedule.seed 5
    AB) out=sceneAB train=$data/train_mix6 lr=5.0e-5 extra="$anneal schedule.max_steps=1000 schedule.seed=5"; from sceneAA ;;
    # as AB, from AB's twins, on 800 scenes more (seeds 141 and 151: 5,600 in all), schedule.seed 6
    AC) out=sceneAC train=$data/train_mix7 lr=5.0e-5 extra="$anneal schedule.max_steps=1000 schedule.seed=6"; from sceneAB ;;
    # as AC, from AC's twins, on 800 scenes more (seeds 161 and 171: 6,400 in all), schedule.seed 7
    AD) out=sceneAD train=$data/train_mix8 lr=5.0e-5 extra="$anneal schedule.max_steps=1000 schedule.seed=7"; from sceneAC ;;
    # AD's 800 new scenes alone (seeds 161 and 171; AD's 6,400 were lost with its machine), from the
    # shipped twins, the rate annealed as AD over 600 steps (5 epochs of 120), schedule.seed 7
    AE) out=newAE train=$data/train_new9 lr=5.0e-5
        extra="$anneal schedule.max_steps=600 schedule.clips_per_epoch=960 schedule.seed=7" ;;
    # as AE on the next 800 new scenes alone (seeds 181 and 191), from the shipped twins, schedule.seed 8
    AF) out=newAF train=$data/train_new10 lr=5.0e-5
        extra="$anneal schedule.max_steps=600 schedule.clips_per_epoch=960 schedule.seed=8" ;;
    # AE's and AF's scenes and 800 new ones (seeds 201 and 211: 2,400 in all), from the shipped twins,
    # annealed over 1,000 steps as AD (5 epochs of 200), schedule.seed 9
    AG) out=mixAG train=$data/train_new11 lr=5.0e-5 extra="$anneal schedule.max_steps=1000 schedule.seed=9" ;;
    # as AG on AG's scenes and 800 new ones (seeds 221 and 231: 3,200 in all), from the shipped twins,
    # schedule.seed 10
    AH) out=mixAH train=$data/train_new12 lr=5.0e-5 extra="$anneal schedule.max_steps=1000 schedule.seed=10" ;;
    # as AH on AH's scenes, schedule.seed 11, the temporal twin with the Tz prior (model.tz_prior: the
    # track's previous depth moved by the camera motion), its new gate at its own rate
    AI) out=tzpriorAI train=$data/train_new12 lr=5.0e-5 extra="$anneal schedule.max_steps=1000 schedule.seed=11 $prior" ;;
    # as AI from the twins shipped after it (the temporal one with the gate raised by 3: stage AJ), on
    # clips of 16 consecutive frames (2 a step: the same 32 frames per step), so the gate trains on a
    # prior up to 15 estimates old instead of 3; schedule.seed 12
    AL) out=longAL train=$data/train_new12 lr=5.0e-5
        extra="$anneal schedule.max_steps=1000 schedule.seed=12 clip.clip_length=16 clip.max_step=1"
        extra+=" schedule.batch_size=2 schedule.clips_per_epoch=400 $prior" ;;
    # as AL, from AL's twins, schedule.seed 13, with 10 % of the training boxes cut to a part of their
    # object (clip.box_fragment): the label head's failure that the prior carries on
    # (docs/results/stage_al/label_head_prior.md)
    AM) out=fragAM train=$data/train_new12 lr=5.0e-5; from longAL
        extra="$anneal schedule.max_steps=1000 schedule.seed=13 clip.clip_length=16 clip.max_step=1"
        extra+=" schedule.batch_size=2 schedule.clips_per_epoch=400 clip.box_fragment=0.1 $prior" ;;
    # as AL with 8 clips a step (128 frames, 4x AL's), from the shipped twins, schedule.seed 14: whether
    # AL's loss came from the long clips or from two scenes a gradient (docs/results/stage_al/validation.md)
    AN) out=longAN train=$data/train_new12 lr=5.0e-5 extra="$anneal schedule.max_steps=1000 schedule.seed=14 $clips16 $prior" ;;
    # as AN on AH's scenes and 800 new ones (seeds 241 and 251: 4,000 in all), from the shipped twins
    # (AN's m2), schedule.seed 15
    AO) out=sceneAO train=$data/train_new13 lr=5.0e-5 extra="$anneal schedule.max_steps=1000 schedule.seed=15 $clips16 $prior" ;;
    # as AO on AO's scenes, from the shipped twins, schedule.seed 16, the temporal twin's gate also
    # reading the prior's age (model.tz_prior_age: 1 / n for n estimates behind it, its weight from zero)
    AP) out=ageAP train=$data/train_new13 lr=5.0e-5 extra="$anneal schedule.max_steps=1000 schedule.seed=16 $clips16 $prior"
        if [ "$kind" = temporal ]; then extra+=" model.tz_prior_age=true"; fi ;;
    # as AO on AO's scenes for 600 steps, from the shipped twins, schedule.seed 17, the temporal twin's
    # clip-first frame (no history behind it) weighing 4 in the per-object terms (loss.first_frame)
    AQ) out=firstAQ train=$data/train_new13 lr=5.0e-5 extra="$anneal schedule.max_steps=600 schedule.seed=17 $clips16 $prior"
        if [ "$kind" = temporal ]; then extra+=" loss.first_frame=4"; fi ;;
    # as AQ from the shipped twins, schedule.seed 18, the temporal twin's own Tz (before the prior's
    # blend) trained in every frame (loss.own_log_tz, as log_tz), no first-frame weight
    AR) out=ownAR train=$data/train_new13 lr=5.0e-5 extra="$anneal schedule.max_steps=600 schedule.seed=18 $clips16 $prior"
        if [ "$kind" = temporal ]; then extra+=" loss.own_log_tz=0.2"; fi ;;
    # AR's recipe without the own-Tz term on clips of 24 frames (6 a step): the memory trains over the
    # history it reads in a video (the shipped model's ADD-S still rises from 16 to 32 frames of history)
    AS) out=longAS train=$data/train_new13 lr=5.0e-5
        extra="$anneal schedule.max_steps=400 schedule.seed=19 clip.clip_length=24 clip.max_step=1"
        extra+=" schedule.batch_size=6 schedule.clips_per_epoch=1200 $prior" ;;
    # AO's recipe from the shipped twins at a held rate of 1e-4 (twice the start of AO to AS's anneal,
    # which moved neither twin): whether the flat curves are the rate's; 300 steps, schedule.seed 20
    AT) out=rateAT train=$data/train_new13 lr=1.0e-4
        extra="schedule.lr_decay=1.0 schedule.max_steps=300 schedule.seed=20 $clips16 $prior" ;;
    # AO's recipe for 600 steps with heads twice as wide (model.head_width 512), warm-started from the
    # shipped twins so that both begin where those are (model/checkpoint.py warm_start): whether the
    # twins, which score on their training scenes about as on new ones (docs/results/fit_gap/), lack
    # capacity; schedule.seed 21
    AU) out=wideAU train=$data/train_new13 lr=5.0e-5
        extra="$anneal schedule.max_steps=600 schedule.seed=21 schedule.keep_every=200 $clips16 $prior"
        extra+=" model.head_width=512" ;;
    # AO's recipe for 600 steps from the shipped twins with the temporal twin's Tz-prior gate held
    # (schedule.gate_lr 0): whether the temporal twin's larger losses in AT and AU came from its gate,
    # which 16-frame clips retrain towards less history than a 60-frame video wants (stage AV:
    # docs/results/stage_av/); schedule.seed 22
    AW) out=heldAW train=$data/train_new13 lr=5.0e-5
        extra="$anneal schedule.max_steps=600 schedule.seed=22 schedule.keep_every=200 $clips16"
        if [ "$kind" = temporal ]; then extra+=" model.tz_prior=true schedule.gate_lr=0"; fi ;;
    # AO's recipe for 1,000 steps, both twins from the shipped single-frame twin, the temporal one
    # grafted on it (memory inputs at zero: model/checkpoint.py warm_start) with a new Tz prior gate
    # (bias -3) at its own rate: the twin's better single-frame features (its first frame leads the
    # shipped temporal model's by 2.0 ADD-S on the test seeds) with the prior, which stages AI and AJ
    # showed to carry most of the history's gain; schedule.seed 23
    AY) out=graftAY train=$data/train_new13 lr=5.0e-5 init=$(shipped_twin single)
        extra="$anneal schedule.max_steps=1000 schedule.seed=23 schedule.keep_every=200 $clips16 $prior" ;;
    # AY's grafted temporal twin on, its temporal block at 5 times the rate (schedule.temporal_lr): in
    # AY the memory's zero-started input weights reached 0.005 and the twins' rotations stayed equal
    # to four digits, so its ADD-S gain was the prior's alone; the single-frame twin from the shipped
    # one (AY's m2), the same recipe (equal budget); schedule.seed 24. Needs stage AY's run.
    AZ) out=memoryAZ train=$data/train_new13 lr=5.0e-5
        extra="$anneal schedule.max_steps=1000 schedule.seed=24 schedule.keep_every=200 $clips16 $prior"
        if [ "$kind" = temporal ]; then init=$runs/graftAY_temporal/last.pt extra+=" schedule.temporal_lr=2.5e-4"; fi ;;
    # as AZ with the rest of the network at a tenth of AZ's rate (5e-6; the temporal block and the gate
    # at AZ's 2.5e-4 and 5e-3): in AZ the memory learned (input weights 0.006 -> 0.020) but both twins
    # lost on validation, so is the loss the memory's learning or the rest drifting? AY's grafted twin
    # again; the single-frame twin from the shipped one at 5e-6 throughout (equal budget); seed 25.
    BA) out=lowrestBA train=$data/train_new13 lr=5.0e-6
        extra="$anneal schedule.max_steps=1000 schedule.seed=25 schedule.keep_every=200 $clips16 $prior"
        if [ "$kind" = temporal ]; then init=$runs/graftAY_temporal/last.pt extra+=" schedule.temporal_lr=2.5e-4"; fi ;;
    # BA's recipe again from BA's ends (both twins), seed 26: in BA the graft scored above AY's for
    # the first time (gate re-set: S +0.28 ADD-S, +0.55 ADD) while the single-frame twin barely
    # moved, so does the memory keep gaining while the rest holds still? Needs stage BA's runs.
    BB) out=lowrestBB train=$data/train_new13 lr=5.0e-6 init=$runs/lowrestBA_$kind/last.pt
        extra="$anneal schedule.max_steps=1000 schedule.seed=26 schedule.keep_every=200 $clips16 $prior"
        if [ "$kind" = temporal ]; then extra+=" schedule.temporal_lr=2.5e-4"; fi ;;
    # BA's recipe from BA's ends again, the temporal block and the gate at 0.4 of BB's rates, seed 27:
    # BB, back at the full rate from BA's end, moved the memory's input weights most in its first
    # 200 steps and lost 0.3 ADD-S, so do smaller steps around BA's end keep its gain? Needs stage BA's runs.
    BC) out=smallstepBC train=$data/train_new13 lr=5.0e-6 init=$runs/lowrestBA_$kind/last.pt
        extra="$anneal schedule.max_steps=1000 schedule.seed=27 schedule.keep_every=200 $clips16 $prior"
        if [ "$kind" = temporal ]; then extra+=" schedule.temporal_lr=1.0e-4 schedule.gate_lr=2.0e-3"; fi ;;
    # the temporal twin alone from BA's end, its temporal block at 1e-3 (4 times BA's) and the rest of
    # the network held (1e-9: Adam moves it by about that a step): the graft's memory input weights are
    # a ninth of the shipped model's (stage BD), so does the memory grow and help when nothing else
    # moves? Both cores (the single-frame twin has nothing this recipe trains); seed 28. Needs BA's run.
    BE) out=memoryBE train=$data/train_new13 lr=1.0e-9 init=$runs/lowrestBA_$kind/last.pt
        extra="schedule.lr_decay=0.6 schedule.lr_decay_every=1 schedule.lr_floor=1.0e-10 schedule.max_steps=1000"
        extra+=" schedule.seed=28 schedule.keep_every=200 $clips16 $prior schedule.threads=2"
        if [ "$kind" = temporal ]; then extra+=" schedule.temporal_lr=1.0e-3"; fi ;;
    *) return 1 ;;
  esac
  out=$runs/${out}_$kind
}
for kind in temporal single; do
  temporal=rnn; [ $kind = single ] && temporal=none
  [ "$STAGE" = BE ] && [ $kind = single ] && continue  # BE trains the temporal block alone
  if continuation $kind; then
    set -- --config config/train_cpu_object.yaml model.temporal=$temporal schedule.threads=1 schedule.bf16=$bf16 \
      schedule.clips_per_epoch=1600 schedule.init_from=$init schedule.size_prior=false schedule.lr=$lr \
      schedule.feature_dropout=$dropout data.root=$train data.val_root=$data/val_hard $extra
  elif [ "$STAGE" = A ]; then
    out=$runs/objA_$kind
    set -- --config config/train_cpu_object.yaml model.temporal=$temporal schedule.threads=1 schedule.bf16=$bf16 \
      schedule.clips_per_epoch=1600 schedule.init_from="$(shipped_twin $kind)" schedule.size_prior=false
  elif [ "$STAGE" = B ]; then
    out=$runs/objB_$kind
    # joint: the encoder and decoders train too (dense stage on), from stage A's weights
    set -- --config config/train_cpu_object.yaml model.temporal=$temporal schedule.threads=1 schedule.bf16=$bf16 \
      schedule.dense=true schedule.size_prior=false schedule.init_from=$runs/objA_$kind/last.pt \
      schedule.init_dense_from=$runs/objD/last.pt \
      schedule.batch_size=2 schedule.clips_per_epoch=400 schedule.lr=5.0e-4 clip.clip_length=6 clip.max_step=6
  else
    echo "train_object.sh: STAGE=$STAGE has scenes but no recipe in continuation()" >&2
    exit 2
  fi
  if [ -f $out/last.pt ]; then
    videopose train --resume $out/last.pt --out $out --quiet >> $out.out 2>&1 &
  else
    videopose train --out $out --quiet "$@" >> $out.out 2>&1 &
  fi
done
wait

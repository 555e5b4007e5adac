#!/usr/bin/env bash
# The exact commands that made the shipped checkpoints (docs/training.md); hours on two cores.
# The object-resolution model (config/train_cpu_object.yaml, model.object_crop 56, 6D rotation):
#   A  the object branch, temporal block and heads alone (no encoder), both twins side by side, one
#      thread each, for the same wall-clock time (the single-frame twin runs more steps a second);
#   D  the encoder and decoders alone (depth, labels) on single frames, both cores, warm-started
#      from the previous shipped single-frame weights (commit 3fa602e);
#   graft  each twin's pose part with D's encoder and decoders (no training step), then stripped:
#      the weights that M starts from;
#   M  both twins' pose parts on the harder scenes (seed 31), lr 1.1e-4, one thread each, float32, the
#      temporal twin with feature dropout 0.3; run with the code of commit fb95dbe, whose dropout masks
#      come from torch's global generator (later code draws them per step, so the same command draws
#      other masks for the temporal twin);
#   N  M's weights on the default and the harder scenes merged, same settings, current code; stopped
#      and resumed across two sessions (the temporal twin's first 1,032 steps shipped on their own
#      before, docs/results/stage_n/);
#   O  N's weights, same scenes, lr 7e-5, both twins without feature dropout (docs/results/stage_o/);
#   P  O's weights, same scenes, the rate annealed from 5e-5 (x 0.6 every 200 steps) over 1,000
#      steps (docs/results/stage_p/; its temporal twin shipped on its own before);
#   T  P's weights on twice the scenes (800 more: seeds 41 and 51, half of them harder), the rate
#      annealed from 5e-5 (x 0.6 every 400 steps) over 2,000 steps (docs/results/stage_t/);
#   V  T's weights stripped to float16 (the shipped stage-T files: a new machine had lost T's runs)
#      on 2,400 scenes (800 more: seeds 61 and 71), the rate annealed as P over 1,000 steps, with
#      bf16 autocast (that machine had AMX; M-T ran in float32) (docs/results/stage_v/);
#   W  V's last checkpoints (float32) on 3,200 scenes (800 more: seeds 81 and 91), as V
#      (docs/results/stage_w/);
#   X  W's last checkpoints on W's scenes, as W with the Tz term weighted 0.5 (docs/results/stage_x/);
#   Y  X's last checkpoints on W's scenes, as W (the Tz term at 0.2) (docs/results/stage_y/);
#   Z  Y's weights stripped to float16 (the shipped stage-Y files: a new machine had lost Y's runs) on
#      W's scenes, as Y with schedule.seed 1 (new clips: W, X and Y all drew seed 0's), in float32
#      (that machine, an AMD EPYC, has no bf16 hardware) (docs/results/stage_z/);
#   Z2 Z's last checkpoints (float32) on W's scenes, as Z with schedule.seed 2 (docs/results/stage_z2/);
#   Z3 Z2's last checkpoints on W's scenes, as Z with schedule.seed 3 (docs/results/stage_z3/);
#   AA Z3's last checkpoints on 4,000 scenes (800 more: seeds 101 and 111), as Z3 with schedule.seed 4
#      (docs/results/stage_aa/);
#   AB AA's last checkpoints on 4,800 scenes (800 more: seeds 121 and 131), as AA with schedule.seed 5
#      (docs/results/stage_ab/);
#   AC AB's last checkpoints on 5,600 scenes (800 more: seeds 141 and 151), as AB with schedule.seed 6
#      (docs/results/stage_ac/);
#   meanAC  means of last checkpoints (videopose average, float16): the temporal model of AB's and
#      AC's, the single-frame model of AA's, AB's and AC's, each the best of its kind on validation
#      (docs/results/stage_ac/validation.md); the single-frame one is the shipped single-frame model;
#   AE the meanAC twins (a new machine had lost AB's, AC's and AD's runs; AD never ended) on AD's 800
#      new scenes alone (seeds 161 and 171), the rate annealed from 5e-5 over 600 steps (5 epochs of
#      120), schedule.seed 7, with bf16 autocast (that machine had AVX-512 BF16) (docs/results/stage_ae/);
#   meanAE  the temporal mean of meanAC's temporal twin and AE's last checkpoint (docs/results/stage_ae/
#      validation.md); AE's single-frame twin trained on the same budget but did not pass, so the
#      single-frame twin stays meanAC's;
#   AF the meanAE twins on 800 newer scenes alone (seeds 181 and 191), as AE with schedule.seed 8
#      (docs/results/stage_af/);
#   meanAF  each twin the mean of its meanAE twin and AF's last checkpoint (docs/results/stage_af/
#      validation.md);
#   AG the meanAF twins on 2,400 scenes (AE's and AF's and 800 new: seeds 201 and 211), annealed from
#      5e-5 over 1,000 steps (5 epochs of 200), schedule.seed 9, bf16 autocast (docs/results/stage_ag/);
#   meanAG  the temporal mean of meanAF's temporal twin and AG's last checkpoint, the single-frame
#      AG's last checkpoint alone (docs/results/stage_ag/validation.md);
#   AH the meanAG twins on 3,200 scenes (AG's and 800 new: seeds 221 and 231), as AG with
#      schedule.seed 10 (docs/results/stage_ah/);
#   meanAH  each twin the mean of its meanAG twin and AH's last checkpoint
#      (docs/results/stage_ah/validation.md);
#   AI the meanAH twins on AH's 3,200 scenes, schedule.seed 11, the temporal twin with the Tz prior
#      (model.tz_prior, its gate at schedule.gate_lr 5e-3) (docs/results/stage_ai/);
#   shipAJ  the temporal model AI's last checkpoint with the gate's bias raised by 3 (stage AJ, set on
#      validation: scripts/shift_tz_gate.py, docs/results/stage_aj/), the single-frame model the mean
#      of meanAH's single-frame twin and AI's last checkpoint (docs/results/stage_ai/validation.md);
#   AN the shipAJ twins on AH's 3,200 scenes, clips of 16 consecutive frames (clip.max_step 1), 8 a
#      step, annealed as AH over 1,000 steps, schedule.seed 14, bf16 autocast, the temporal twin's gate
#      at schedule.gate_lr 5e-3 (docs/results/stage_an/); stopped and resumed once, at step 100;
#   shipAN  each twin the mean of its shipAJ twin and AN's last checkpoint (docs/results/stage_an/validation.md);
#   AO the shipAN twins on 4,000 scenes (AH's and 800 new: seeds 241 and 251), as AN with
#      schedule.seed 15, in float32 (the AMD EPYC again) (docs/results/stage_ao/); stopped and resumed
#      at steps 300 and 955 (temporal) and 300 (single-frame);
#   shipAO  the temporal model shipAN's (AO's temporal candidates did not pass), the single-frame model the
#      mean of shipAN's single-frame twin and AO's last checkpoint (docs/results/stage_ao/validation.md);
#   (AP, the gate reading the prior's age, shipped neither twin: docs/results/stage_ap/validation.md)
#   AQ the shipAO twins on AO's scenes for 600 steps, schedule.seed 17, the temporal twin's clip-first
#      frame weighing 4 in the per-object terms (loss.first_frame) (docs/results/stage_aq/); stopped and
#      resumed at steps 450 and 496 (temporal), 483 and 537 (single-frame);
#   shipAQ  the temporal model shipAO's (AQ's temporal candidates did not pass), the single-frame model the
#      mean of shipAO's single-frame twin and AQ's last checkpoint (docs/results/stage_aq/validation.md);
#   AR the shipAQ twins on AO's scenes for 600 steps, schedule.seed 18, the temporal twin's own Tz
#      (before the prior's blend) trained in every frame (loss.own_log_tz 0.2) (docs/results/stage_ar/);
#      stopped and resumed at steps 199 (temporal) and 213 (single-frame);
#   shipAR  the temporal model shipAQ's (AR's temporal candidates did not pass), the single-frame model the
#      mean of shipAQ's single-frame twin and AR's last checkpoint (docs/results/stage_ar/validation.md);
#   (AS to AV shipped neither twin: docs/results/stage_as/ to stage_av/)
#   AW the shipAR twins on AO's scenes for 600 steps, schedule.seed 22, bf16 autocast, the temporal twin's
#      Tz-prior gate held (schedule.gate_lr 0) (docs/results/stage_aw/); stopped and resumed at step 550
#      (temporal);
#   shipAW  the temporal model shipAR's (AW's temporal candidates did not pass), the single-frame model the
#      mean of shipAR's single-frame twin and AW's last checkpoint (docs/results/stage_aw/validation.md);
#   AY the shipAW single-frame twin on AO's scenes for 1,000 steps, schedule.seed 23 (docs/results/stage_ay/;
#      stopped and resumed at step 600); the temporal model grafted on it in the same stage did not pass
#      and is not trained here (`STAGE=AY bash scripts/train_object.sh` has it);
#   final  the temporal model shipAW's, the single-frame model the mean of shipAW's single-frame twin and
#      AY's last checkpoint (docs/results/stage_ay/validation.md).
# The steps are where each run was stopped. A, D, T, Z3, AA, AB, AC, AN, AO, AQ, AR, AW and AY were stopped and resumed (--resume); resuming
# continues the same schedule, data order and random state.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source scripts/bootstrap.sh
source scripts/synth_once.sh
A_TEMPORAL=10213 A_SINGLE=10884 D_STEPS=5433
M_TEMPORAL=843 M_SINGLE=922 N_TEMPORAL=2101 N_SINGLE=2061
O_TEMPORAL=864 O_SINGLE=939 P_STEPS=1000 T_STEPS=2000 V_STEPS=1000 W_STEPS=1000 X_STEPS=1000 Y_STEPS=1000
Z_STEPS=1000 Z2_STEPS=1000 Z3_STEPS=1000 AA_STEPS=1000 AB_STEPS=1000 AC_STEPS=1000 AE_STEPS=600 AF_STEPS=600
AG_STEPS=1000 AH_STEPS=1000 AI_STEPS=1000 AN_STEPS=1000 AO_STEPS=1000 AQ_STEPS=600 AR_STEPS=600 AW_STEPS=600 AY_STEPS=1000
data=out/data runs=out/runs
synth_once $data/train_obj --sequences 400 --frames 30 --seed 11 --width 320 --height 240
synth_once $data/val_obj --sequences 4 --frames 60 --seed 12
for kind in temporal single; do
  temporal=rnn steps=$A_TEMPORAL; [ $kind = single ] && temporal=none steps=$A_SINGLE
  videopose train --config config/train_cpu_object.yaml --out $runs/objA_$kind --quiet model.temporal=$temporal \
    schedule.threads=1 schedule.bf16=true schedule.clips_per_epoch=1600 schedule.max_steps=$steps &
done
wait
git show 3fa602e:videopose_ros/weights/videopose_cpu_single.pt > $runs/paper_form_single.pt
videopose train --config config/train_cpu_object.yaml --out $runs/objD --quiet model.temporal=none \
  schedule.threads=2 schedule.bf16=true schedule.dense=true schedule.size_prior=false \
  schedule.init_from=$runs/paper_form_single.pt schedule.keep_every=500 schedule.clips_per_epoch=4000 \
  clip.clip_length=1 clip.max_step=1 loss.rotation_points=0 loss.log_tz=0 loss.center=0 schedule.max_steps=$D_STEPS
for kind in temporal single; do
  temporal=rnn; [ $kind = single ] && temporal=none
  videopose train --config config/train_cpu_object.yaml --out $runs/graft_$kind --quiet model.temporal=$temporal \
    schedule.size_prior=false schedule.init_from=$runs/objA_$kind/last.pt schedule.init_dense_from=$runs/objD/last.pt \
    schedule.max_steps=0
done
videopose strip $runs/graft_temporal/last.pt $runs/graft_temporal.pt --half
videopose strip $runs/graft_single/last.pt $runs/graft_single.pt --half
hard="--occluders --motion-blur --exposure-changes --noise 4"
synth_once $data/train_hard --sequences 400 --frames 30 --seed 31 --width 320 --height 240 $hard
synth_once $data/val_hard --sequences 4 --frames 60 --seed 32 $hard
[ -d $data/train_mix ] || videopose merge $data/train_mix $data/train_obj $data/train_hard
synth_once $data/train_more --sequences 400 --frames 30 --seed 41 --width 320 --height 240
synth_once $data/train_hard_more --sequences 400 --frames 30 --seed 51 --width 320 --height 240 $hard
[ -d $data/train_mix2 ] || videopose merge $data/train_mix2 $data/train_obj $data/train_hard $data/train_more $data/train_hard_more
synth_once $data/train_more61 --sequences 400 --frames 30 --seed 61 --width 320 --height 240
synth_once $data/train_hard71 --sequences 400 --frames 30 --seed 71 --width 320 --height 240 $hard
[ -d $data/train_mix3 ] || videopose merge $data/train_mix3 $data/train_obj $data/train_hard $data/train_more $data/train_hard_more \
  $data/train_more61 $data/train_hard71
scene_batch $data 81 91 train_mix4 train_mix3
scene_batch $data 101 111 train_mix5 train_mix4
scene_batch $data 121 131 train_mix6 train_mix5
scene_batch $data 141 151 train_mix7 train_mix6
scene_batch $data 161 171 train_new9
scene_batch $data 181 191 train_new10
scene_batch $data 201 211 train_new11 train_new9 train_new10
scene_batch $data 221 231 train_new12 train_new11
scene_batch $data 241 251 train_new13 train_new12
anneal="schedule.lr_decay=0.6 schedule.lr_decay_every=1 schedule.lr_floor=1.0e-6"
for stage in M N O P T V W X Y Z Z2 Z3 AA AB AC AE AF AG AH AI AN AO AQ AR AW AY; do
  for kind in temporal single; do
    [ $stage = AY ] && [ $kind = temporal ] && continue
    temporal=rnn dropout=0.3 bf16=false m_steps=$M_TEMPORAL n_steps=$N_TEMPORAL o_steps=$O_TEMPORAL
    [ $kind = single ] && temporal=none dropout=0 m_steps=$M_SINGLE n_steps=$N_SINGLE o_steps=$O_SINGLE
    case $stage in
      M) out=memM init=$runs/graft_$kind.pt train=$data/train_hard lr=1.1e-4 extra="schedule.max_steps=$m_steps" ;;
      N) out=mixN init=$runs/memM_$kind/last.pt train=$data/train_mix lr=1.1e-4 extra="schedule.max_steps=$n_steps" ;;
      O) out=mixO init=$runs/mixN_$kind/last.pt train=$data/train_mix lr=7.0e-5 dropout=0 extra="schedule.max_steps=$o_steps" ;;
      P) out=mixP init=$runs/mixO_$kind/last.pt train=$data/train_mix lr=5.0e-5 dropout=0
         extra="$anneal schedule.max_steps=$P_STEPS" ;;
      T) out=mixT init=$runs/mixP_$kind/last.pt train=$data/train_mix2 lr=5.0e-5 dropout=0
         extra="$anneal schedule.max_steps=$T_STEPS schedule.clips_per_epoch=3200" ;;
      V) out=mixV init=$runs/mixT_$kind.pt train=$data/train_mix3 lr=5.0e-5 dropout=0 bf16=true
         extra="$anneal schedule.max_steps=$V_STEPS" ;;
      W) out=mixW init=$runs/mixV_$kind/last.pt train=$data/train_mix4 lr=5.0e-5 dropout=0 bf16=true
         extra="$anneal schedule.max_steps=$W_STEPS" ;;
      X) out=tzX init=$runs/mixW_$kind/last.pt train=$data/train_mix4 lr=5.0e-5 dropout=0 bf16=true
         extra="$anneal schedule.max_steps=$X_STEPS loss.log_tz=0.5" ;;
      Y) out=mixY init=$runs/tzX_$kind/last.pt train=$data/train_mix4 lr=5.0e-5 dropout=0 bf16=true
         extra="$anneal schedule.max_steps=$Y_STEPS" ;;
      Z) out=seedZ init=$runs/mixY_$kind.pt train=$data/train_mix4 lr=5.0e-5 dropout=0
         extra="$anneal schedule.max_steps=$Z_STEPS schedule.seed=1" ;;
      Z2) out=seedZ2 init=$runs/seedZ_$kind/last.pt train=$data/train_mix4 lr=5.0e-5 dropout=0
         extra="$anneal schedule.max_steps=$Z2_STEPS schedule.seed=2" ;;
      Z3) out=seedZ3 init=$runs/seedZ2_$kind/last.pt train=$data/train_mix4 lr=5.0e-5 dropout=0
         extra="$anneal schedule.max_steps=$Z3_STEPS schedule.seed=3" ;;
      AA) out=sceneAA init=$runs/seedZ3_$kind/last.pt train=$data/train_mix5 lr=5.0e-5 dropout=0
         extra="$anneal schedule.max_steps=$AA_STEPS schedule.seed=4" ;;
      AB) out=sceneAB init=$runs/sceneAA_$kind/last.pt train=$data/train_mix6 lr=5.0e-5 dropout=0
         extra="$anneal schedule.max_steps=$AB_STEPS schedule.seed=5" ;;
      AC) out=sceneAC init=$runs/sceneAB_$kind/last.pt train=$data/train_mix7 lr=5.0e-5 dropout=0
         extra="$anneal schedule.max_steps=$AC_STEPS schedule.seed=6" ;;
      AE) out=newAE init=$runs/meanAC_$kind.pt train=$data/train_new9 lr=5.0e-5 dropout=0 bf16=true
         extra="$anneal schedule.max_steps=$AE_STEPS schedule.clips_per_epoch=960 schedule.seed=7" ;;
      AF) out=newAF init=$runs/meanAE_$kind.pt train=$data/train_new10 lr=5.0e-5 dropout=0 bf16=true
         extra="$anneal schedule.max_steps=$AF_STEPS schedule.clips_per_epoch=960 schedule.seed=8" ;;
      AG) out=mixAG init=$runs/meanAF_$kind.pt train=$data/train_new11 lr=5.0e-5 dropout=0 bf16=true
         extra="$anneal schedule.max_steps=$AG_STEPS schedule.seed=9" ;;
      AH) out=mixAH init=$runs/meanAG_$kind.pt train=$data/train_new12 lr=5.0e-5 dropout=0 bf16=true
         extra="$anneal schedule.max_steps=$AH_STEPS schedule.seed=10" ;;
      AI) out=tzpriorAI init=$runs/meanAH_$kind.pt train=$data/train_new12 lr=5.0e-5 dropout=0 bf16=true
         extra="$anneal schedule.max_steps=$AI_STEPS schedule.seed=11"
         if [ $kind = temporal ]; then extra+=" model.tz_prior=true schedule.gate_lr=5.0e-3"; fi ;;
      AN) out=longAN init=$runs/shipAJ_$kind.pt train=$data/train_new12 lr=5.0e-5 dropout=0 bf16=true
         extra="$anneal schedule.max_steps=$AN_STEPS schedule.seed=14 clip.clip_length=16 clip.max_step=1"
         extra+=" schedule.batch_size=8"
         if [ $kind = temporal ]; then extra+=" model.tz_prior=true schedule.gate_lr=5.0e-3"; fi ;;
      AO) out=sceneAO init=$runs/shipAN_$kind.pt train=$data/train_new13 lr=5.0e-5 dropout=0
         extra="$anneal schedule.max_steps=$AO_STEPS schedule.seed=15 clip.clip_length=16 clip.max_step=1"
         extra+=" schedule.batch_size=8"
         if [ $kind = temporal ]; then extra+=" model.tz_prior=true schedule.gate_lr=5.0e-3"; fi ;;
      AQ) out=firstAQ init=$runs/shipAO_$kind.pt train=$data/train_new13 lr=5.0e-5 dropout=0
         extra="$anneal schedule.max_steps=$AQ_STEPS schedule.seed=17 clip.clip_length=16 clip.max_step=1"
         extra+=" schedule.batch_size=8"
         if [ $kind = temporal ]; then extra+=" model.tz_prior=true schedule.gate_lr=5.0e-3 loss.first_frame=4"; fi ;;
      AR) out=ownAR init=$runs/shipAQ_$kind.pt train=$data/train_new13 lr=5.0e-5 dropout=0
         extra="$anneal schedule.max_steps=$AR_STEPS schedule.seed=18 clip.clip_length=16 clip.max_step=1"
         extra+=" schedule.batch_size=8"
         if [ $kind = temporal ]; then extra+=" model.tz_prior=true schedule.gate_lr=5.0e-3 loss.own_log_tz=0.2"; fi ;;
      AW) out=heldAW init=$runs/shipAR_$kind.pt train=$data/train_new13 lr=5.0e-5 dropout=0 bf16=true
         extra="$anneal schedule.max_steps=$AW_STEPS schedule.seed=22 schedule.keep_every=200 clip.clip_length=16"
         extra+=" clip.max_step=1 schedule.batch_size=8"
         if [ $kind = temporal ]; then extra+=" model.tz_prior=true schedule.gate_lr=0"; fi ;;
      AY) out=graftAY init=$runs/shipAW_$kind.pt train=$data/train_new13 lr=5.0e-5 dropout=0 bf16=true
         extra="$anneal schedule.max_steps=$AY_STEPS schedule.seed=23 schedule.keep_every=200 clip.clip_length=16"
         extra+=" clip.max_step=1 schedule.batch_size=8" ;;
    esac
    videopose train --config config/train_cpu_object.yaml --out $runs/${out}_$kind --quiet model.temporal=$temporal \
      schedule.threads=1 schedule.bf16=$bf16 schedule.clips_per_epoch=1600 schedule.init_from=$init \
      schedule.size_prior=false schedule.lr=$lr schedule.feature_dropout=$dropout data.root=$train \
      data.val_root=$data/val_hard $extra &
  done
  wait
  if [ $stage = T ] || [ $stage = Y ]; then
    for kind in temporal single; do videopose strip $runs/mix${stage}_$kind/last.pt $runs/mix${stage}_$kind.pt --half; done
  fi
  if [ $stage = AC ]; then
    videopose average $runs/meanAC_temporal.pt $runs/sceneAB_temporal/last.pt $runs/sceneAC_temporal/last.pt --half
    videopose average $runs/meanAC_single.pt $runs/sceneAA_single/last.pt $runs/sceneAB_single/last.pt \
      $runs/sceneAC_single/last.pt --half
  fi
  if [ $stage = AE ]; then
    videopose average $runs/meanAE_temporal.pt $runs/meanAC_temporal.pt $runs/newAE_temporal/last.pt --half
    cp $runs/meanAC_single.pt $runs/meanAE_single.pt
  fi
  if [ $stage = AF ]; then
    videopose average $runs/meanAF_temporal.pt $runs/meanAE_temporal.pt $runs/newAF_temporal/last.pt --half
    videopose average $runs/meanAF_single.pt $runs/meanAE_single.pt $runs/newAF_single/last.pt --half
  fi
  if [ $stage = AG ]; then
    videopose average $runs/meanAG_temporal.pt $runs/meanAF_temporal.pt $runs/mixAG_temporal/last.pt --half
    videopose strip $runs/mixAG_single/last.pt $runs/meanAG_single.pt --half
  fi
  if [ $stage = AH ]; then
    videopose average $runs/meanAH_temporal.pt $runs/meanAG_temporal.pt $runs/mixAH_temporal/last.pt --half
    videopose average $runs/meanAH_single.pt $runs/meanAG_single.pt $runs/mixAH_single/last.pt --half
  fi
  if [ $stage = AI ]; then
    videopose strip $runs/tzpriorAI_temporal/last.pt $runs/tzpriorAI_temporal.pt --half
    python scripts/shift_tz_gate.py $runs/tzpriorAI_temporal.pt $runs/shipAJ_temporal.pt --by 3 --half
    videopose average $runs/shipAJ_single.pt $runs/meanAH_single.pt $runs/tzpriorAI_single/last.pt --half
  fi
  if [ $stage = AN ]; then
    videopose average $runs/shipAN_temporal.pt $runs/shipAJ_temporal.pt $runs/longAN_temporal/last.pt --half
    videopose average $runs/shipAN_single.pt $runs/shipAJ_single.pt $runs/longAN_single/last.pt --half
  fi
  if [ $stage = AO ]; then
    cp $runs/shipAN_temporal.pt $runs/shipAO_temporal.pt
    videopose average $runs/shipAO_single.pt $runs/shipAN_single.pt $runs/sceneAO_single/last.pt --half
  fi
  if [ $stage = AQ ]; then
    cp $runs/shipAO_temporal.pt $runs/shipAQ_temporal.pt
    videopose average $runs/shipAQ_single.pt $runs/shipAO_single.pt $runs/firstAQ_single/last.pt --half
  fi
  if [ $stage = AR ]; then
    cp $runs/shipAQ_temporal.pt $runs/shipAR_temporal.pt
    videopose average $runs/shipAR_single.pt $runs/shipAQ_single.pt $runs/ownAR_single/last.pt --half
  fi
  if [ $stage = AW ]; then
    cp $runs/shipAR_temporal.pt $runs/shipAW_temporal.pt
    videopose average $runs/shipAW_single.pt $runs/shipAR_single.pt $runs/heldAW_single/last.pt --half
  fi
done
cp $runs/shipAW_temporal.pt videopose_ros/weights/videopose_cpu.pt
videopose average videopose_ros/weights/videopose_cpu_single.pt $runs/shipAW_single.pt $runs/graftAY_single/last.pt --half

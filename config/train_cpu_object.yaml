# The CPU VideoPose with the object-resolution branch (a 56x56 image crop per object, model.object_crop)
# and the 6D rotation, trained in two stages (scripts/train_shipped.sh): first the object branch,
# temporal block and heads alone on clips of crops (schedule.dense: false, no encoder), then all of
# it jointly (schedule.dense: true, warm-started). The loss is disentangled: rotation by model-point
# distances under the rotation alone, depth by |log Tz ratio|, the centre in box units (README,
# "Training"; measured levers in ../shared/notes/training-on-cpu.md).
model:
  num_classes: 21
  input_height: 240
  input_width: 320
  width: 0.25
  encoder_norm: batch
  embed_channels: 32
  decoder_channels: 32
  roi_size: 7
  sampling_ratio: 2
  temporal: rnn
  memory_channels: 64
  fused_channels: 128
  head_width: 256
  freeze_encoder: false
  rotation: allocentric
  tz: box_scale
  rotation_form: 6d
  object_crop: 56
  object_channels: 128
data:
  root: out/data/train_obj
  split: train
  val_root: out/data/val_obj
  val_split: keyframe
  val_boxes: gt
  workers: 1
  model_points: 300
clip:
  clip_length: 4
  max_step: 4
  input_height: 240
  input_width: 320
  max_objects: 8
  augment: true
  box_growth: 0.2
loss:
  depth: 1.0
  label: 1.0
  pose: 0.0
  reg: 0.0
  inner_prod: 0.0
  translation: 0.0
  rotation_points: 1.0
  log_tz: 0.2
  center: 0.1
schedule:
  epochs: 1000
  max_steps: null
  clips_per_epoch: 800
  batch_size: 8
  lr: 1.0e-3
  weight_decay: 1.0e-5
  lr_decay: 0.8
  lr_decay_every: 5
  lr_floor: 1.0e-5
  checkpoint_every: 50
  keep_every: 1000
  log_every: 1
  seed: 0
  threads: null
  init_from: null
  size_prior: true
  dense: false
  bf16: false

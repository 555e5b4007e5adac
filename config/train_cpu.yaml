# Training of the CPU-sized VideoPose on synthetic data (the shipped weights; README, "Training").
# Paper schedule (Adam 5e-4 / 1e-5, lr x0.8 every 5 epochs down to 1e-6), with short epochs of
# 200 clips so that the schedule and the validation run within a CPU budget.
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
data:
  root: out/data/train
  split: train
  val_root: out/data/val
  val_split: train
  val_boxes: gt
  workers: 1
  model_points: 500
clip:
  clip_length: 6
  max_step: 6
  input_height: 240
  input_width: 320
  max_objects: 8
  augment: true
  box_growth: 0.1
loss:
  depth: 1.0
  label: 1.0
  pose: 1.0
  reg: 1.0
  inner_prod: 1.0
  translation: 1.0
schedule:
  epochs: 100
  max_steps: null
  clips_per_epoch: 200
  batch_size: 2
  lr: 5.0e-4
  weight_decay: 1.0e-5
  lr_decay: 0.8
  lr_decay_every: 5
  lr_floor: 1.0e-6
  checkpoint_every: 50
  keep_every: 500
  log_every: 1
  seed: 0
  threads: null
  init_from: null
  size_prior: true

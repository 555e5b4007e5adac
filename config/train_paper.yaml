# The paper's training: VGG-16 VideoPose at 640x480, 10-frame clips 1:n:10n (n in 1..10) ending
# on a key frame, Adam 5e-4 / 1e-5, lr x0.8 every 5 epochs down to 1e-6 (a GPU job; run it under
# torchrun for several GPUs). Point data.root at YCB-Video (or a 640x480 synthetic set).
model:
  num_classes: 21
  input_height: 480
  input_width: 640
  width: 1.0
  encoder_norm: none
  embed_channels: 64
  decoder_channels: 64
  roi_size: 7
  sampling_ratio: 2
  temporal: rnn
  memory_channels: 128
  fused_channels: 256
  head_width: 512
  freeze_encoder: false
  rotation: egocentric
  tz: absolute
data:
  root: data/YCB_Video_Dataset
  split: train
  val_root: null
  val_split: keyframe
  val_boxes: gt
  workers: 4
  model_points: 1000
clip:
  clip_length: 10
  max_step: 10
  input_height: 480
  input_width: 640
  max_objects: 10
  augment: true
  box_growth: 0.1
loss:
  depth: 1.0
  label: 1.0
  pose: 1.0
  reg: 1.0
  inner_prod: 1.0
  translation: 0.0
schedule:
  epochs: 50
  max_steps: null
  clips_per_epoch: null
  batch_size: 2
  lr: 5.0e-4
  weight_decay: 1.0e-5
  lr_decay: 0.8
  lr_decay_every: 5
  lr_floor: 1.0e-6
  checkpoint_every: 1000
  log_every: 10
  seed: 0
  threads: null
  init_from: null
  size_prior: false

# CPU-sized VideoPose: quarter-width VGG-16 at 320x240 and a narrower temporal block and heads,
# so that the model runs in real time on two CPU cores (see README, "Speed").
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

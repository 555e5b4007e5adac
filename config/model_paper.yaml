# The VideoPose network of the paper: VGG-16 (PoseCNN's taps conv4_3 / conv5_3) at 640x480,
# simple recurrent block with 128 memory and 256 fused channels, 512-wide regressors.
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

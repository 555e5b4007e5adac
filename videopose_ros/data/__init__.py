"""Data: the YCB-Video reader, the synthetic generator and clip sampling for training."""

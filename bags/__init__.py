"""YCB-Video -> MCAP conversion, bag reading, playback over DDS and replay evaluation."""

"""The inference room: the streaming engine and what it runs per frame (proposals, tracks, camera
motion, depth measurement and world-frame fusion). ``frames`` holds its plain data types and
imports no torch, so message adapters and command-line help stay light."""

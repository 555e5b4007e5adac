"""The ROS 2 node. Not built yet: the streaming engine it wraps comes in a later issue."""

import sys


def main() -> None:
    print("pose_node: not built yet; the streaming inference engine it wraps is still to come", file=sys.stderr)
    sys.exit(1)

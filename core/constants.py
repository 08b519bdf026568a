"""Defaults that several layers share, each defined once.

They describe the KITTI recording car, which is what pairvo falls back to where a source does not
say: the rendered scenarios, the real dev clips and the shipped models all come from that rig.
"""

from __future__ import annotations

#: the camera height above the road (m) used where neither the caller nor the source gives one: KITTI's car
DEFAULT_CAMERA_HEIGHT_M = 1.65
#: KITTI odometry's frame interval (s; 10 Hz): the time between frames where a source records no times
KITTI_FRAME_INTERVAL_S = 0.1

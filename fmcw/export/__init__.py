"""Recordings other tools read: ROS 2 bags and Rerun recordings (``fmcw export``).

:func:`read_inputs` turns point files, skeleton files (one person, or one per
track), track files (TRACKS.npz), ``fmcw live --record`` folders and captures
into radars, skeletons and tracks on one time line
(:mod:`fmcw.export.inputs`); :func:`write_ros2` writes a rosbag2 folder with
MCAP storage through rosbags (:mod:`fmcw.export.ros2`, extra ``ros2``);
:func:`write_rerun` writes a ``.rrd`` through rerun-sdk
(:mod:`fmcw.export.rrd`, extra ``rerun``). Both libraries are imported only
when a file is written, so ``import fmcw.export`` works without them.
"""

from .inputs import RadarInput, SkeletonInput, TracksInput, read_inputs
from .ros2 import POINTCLOUD_TOPIC, TRACKS_TOPIC, write_ros2
from .rrd import write_rerun

__all__ = ["RadarInput", "SkeletonInput", "TracksInput", "read_inputs", "write_ros2", "write_rerun", "POINTCLOUD_TOPIC",
           "TRACKS_TOPIC", "FORMATS"]

#: ``fmcw export --format`` choices.
FORMATS = ("ros2", "rerun")

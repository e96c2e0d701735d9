"""The Multimodal Perception Integrator (MPI): the fusion core of the paper's sections 3.2-3.4.

    from mpi import DetectedObject, Integrator, UNKNOWN
    mpi = Integrator()                          # the paper's literal algorithm
    fused = mpi.process(DetectedObject("unknown", 0.0, "person", 0.4, pose, pose_err, t, "lidar"))
    mpi.events                                  # created / updated / removed, with uids

Pure Python, no transport or I/O; see `../shared/design/MPI.md` and `mpi/README.md`.
"""

from mpi.errors import InvalidObject, InvalidSettings
from mpi.fusion import Fusion, FusionRules
from mpi.growth import GrowthModel, LinearGrowth
from mpi.integrator import Event, Integrator
from mpi.labels import fuse_label
from mpi.matching import BestMatch, FirstMatch, Matcher
from mpi.objects import UNKNOWN, DetectedObject, FusedObject, wrap_angle
from mpi.pose import fuse_pose
from mpi.settings import FusionSettings, TypeGrowth, load_settings, settings_from_mapping
from mpi.sorting import NineSubsetSorter, SetOrderSorter, Sorter

__all__ = [
    "UNKNOWN",
    "BestMatch",
    "DetectedObject",
    "Event",
    "FirstMatch",
    "FusedObject",
    "Fusion",
    "FusionRules",
    "FusionSettings",
    "GrowthModel",
    "Integrator",
    "InvalidObject",
    "InvalidSettings",
    "LinearGrowth",
    "Matcher",
    "NineSubsetSorter",
    "SetOrderSorter",
    "Sorter",
    "TypeGrowth",
    "fuse_label",
    "fuse_pose",
    "load_settings",
    "settings_from_mapping",
    "wrap_angle",
]

"""avatar's engine: BVH, kinematics, conversion to the maximal skeleton, motion graphs.

numpy, scipy and the standard library only. Rendering lives in engine.render,
imported lazily by whoever needs it.
"""

from .bvh import BvhError, load_bvh, parse_bvh, save_bvh
from .motion import Motion
from .resample import resample
from .retarget import ConversionError, MappingReport, convert, to_maximal
from .skeleton import Skeleton, load_skeleton

__version__ = "0.1.0"

__all__ = ["BvhError", "Motion", "load_bvh", "parse_bvh", "save_bvh", "__version__"]
__all__ += ["ConversionError", "MappingReport", "Skeleton", "convert", "load_skeleton", "resample", "to_maximal"]

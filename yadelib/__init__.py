"""yadelib: powder-bed scenes for YADE (and LAMMPS), built the way an SLS machine lays them down.

Engine-free parts import without YADE: ``config`` (the scene), ``psd`` (size distributions),
``bed`` (the bed data type), ``contact`` (contact-law parameters), ``levelling``.
The YADE parts (``engine``, ``deposition``) import YADE when they are imported.
"""
from .config import ConfigError, Scene, load_scene, save_scene  # noqa: F401
from .bed import Bed  # noqa: F401

"""sphcore: 3D SPH fluid simulation with a C++ core (CPU and CUDA backends)."""

from .errors import BackendError, SceneError, SimulationError
from .scene import Block, Camera, Light, Scene, load_scene, scenes
from .solver import Solver, backends, build_info

__version__ = "0.1.0"

__all__ = [
    "BackendError", "SceneError", "SimulationError", "Block", "Camera", "Light", "Scene",
    "load_scene", "scenes", "Solver", "backends", "build_info",
]

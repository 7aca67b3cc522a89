"""Built-in scenes (initial conditions and run metadata) and their registry."""

from jaxsph.scenes import collision as collision
from jaxsph.scenes import conduction as conduction
from jaxsph.scenes import droplet as droplet
from jaxsph.scenes import slab as slab
from jaxsph.scenes import spinodal as spinodal
from jaxsph.scenes.registry import Scene as Scene
from jaxsph.scenes.registry import SceneSetup as SceneSetup
from jaxsph.scenes.registry import get_scene as get_scene
from jaxsph.scenes.registry import resolve as resolve
from jaxsph.scenes.registry import scene_names as scene_names

__all__ = [
    "Scene",
    "SceneSetup",
    "collision",
    "conduction",
    "droplet",
    "get_scene",
    "resolve",
    "scene_names",
    "slab",
    "spinodal",
]

from jaxsph.core.lazy import lazy_attributes  # noqa: E402 (submodules not imported above)

__getattr__ = lazy_attributes(__name__)

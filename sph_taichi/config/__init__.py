"""Scene configuration: schema, loading with --set overrides, validation."""
from .loader import ConfigError, load_scene, scene_from_dict, scene_to_dict
from .schema import Scene

__all__ = ["ConfigError", "Scene", "load_scene", "scene_from_dict", "scene_to_dict"]

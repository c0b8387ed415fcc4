"""Scenes: the scene.json schema, the object catalog, object geometry, mesh utilities, pictures.

Rendering (matplotlib) and the CLI tables (rich) are imported from their submodules
(`hoigen.scene.render`, `hoigen.scene.check`) so that importing the scene stays light.
"""

from hoigen.scene.catalog import (
    BOX_CATEGORY,
    CATEGORIES,
    Category,
    SupportTop,
    catalog_mesh,
    support_top,
)
from hoigen.scene.mesh import (
    fit_to_size,
    footprint_polygon,
    load_user_mesh,
    sample_surface,
    signed_distance,
)
from hoigen.scene.objects import (
    ObjectGeometry,
    Support,
    object_geometry,
    pose_matrix,
    resting_on,
    stacking_order,
    support_under,
)
from hoigen.scene.schema import (
    HumanStart,
    Room,
    Scene,
    SceneObject,
    load_scene,
    parse_scene,
    validate_scene_geometry,
)

__all__ = [
    "BOX_CATEGORY", "CATEGORIES", "Category", "SupportTop", "catalog_mesh", "support_top",
    "fit_to_size", "footprint_polygon", "load_user_mesh", "sample_surface", "signed_distance",
    "ObjectGeometry", "Support", "object_geometry", "pose_matrix", "resting_on", "stacking_order",
    "support_under",
    "HumanStart", "Room", "Scene", "SceneObject", "load_scene", "parse_scene",
    "validate_scene_geometry",
]

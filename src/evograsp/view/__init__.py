"""3D views of objects and grasps: one scene description → self-contained HTML, GLB, served viewer."""

from evograsp.view.glb import build_glb_scene, write_glb
from evograsp.view.html import scene_html, write_html
from evograsp.view.scene import GraspScene, GraspView, body_frames, grasp_scene, hand_parts, scene_payload

__all__ = [
    "GraspScene",
    "GraspView",
    "body_frames",
    "build_glb_scene",
    "grasp_scene",
    "hand_parts",
    "scene_html",
    "scene_payload",
    "write_glb",
    "write_html",
]

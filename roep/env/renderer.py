"""SAPIEN 3 renderer of the tabletop: one scene holding the table, lights, a camera and all 21 objects.

Objects are built once and parked far below the floor when a scene does not use them, so switching
scenes only moves actors. Frames come with SAPIEN's actor segmentation, which counts the pixels of
each object: the exact occlusion answer that the scene generator only approximates.
"""
from __future__ import annotations

import numpy as np

from roep.objects import CATALOG, NAMES
from roep.scenes import Scene, validate_scene
from roep.scenes.appearance import FIXED, FLOOR_COLOR, TABLE_COLOR, Appearance
from roep.scenes.geometry import (
    CAMERA_FOVY,
    CAMERA_PITCH,
    TABLE_HEIGHT,
    TABLE_RADIUS,
    camera_pose,
    camera_quat,
    check_framing,
    check_view,
    frame_shape,
    intrinsics,
)
from roep.objects.primitives import quat_axis_angle

SHADERS = ("minimal", "default")
PARKED = (0.0, 0.0, -50.0)  # below the floor, out of every view
AMBIENT = (0.45, 0.45, 0.45)
LIGHTS = (((0.3, 0.2, -1.0), (0.55, 0.55, 0.55)), ((-0.4, -0.3, -0.6), (0.25, 0.25, 0.25)))  # (direction, colour)


class RenderDeviceError(RuntimeError):
    """No Vulkan device that SAPIEN can render with."""


def _device_error(exc: Exception) -> RenderDeviceError:
    return RenderDeviceError(
        f"SAPIEN found no Vulkan rendering device ({str(exc).strip().splitlines()[0] if str(exc) else exc!r}). "
        "Run ./scripts/setup.sh, which installs Mesa's lavapipe CPU driver (Mesa >= 24.3), "
        "or install an NVIDIA driver."
    )


class TabletopRenderer:
    """Renders scenes from the 12 viewpoints of the robot's ring.

    `render(scene, view)` returns (rgb, visible): rgb a uint8 H x W x 3 array, visible a dict from
    each object name in the scene to its number of pixels in the image.
    """

    def __init__(self, resolution: int = 256, shader: str = "minimal", framing: str = "square",
                 skip_brdf_table: bool = True):
        if not isinstance(resolution, (int, np.integer)) or resolution < 16:
            raise ValueError(f"resolution must be an integer >= 16, got {resolution!r}")
        self.framing = check_framing(framing)
        if shader not in SHADERS:
            raise ValueError(f"unknown shader {shader!r}; valid shaders: {', '.join(SHADERS)}")
        self.resolution = int(resolution)
        self.shader = shader
        try:
            import sapien
        except ImportError as exc:  # pragma: no cover - set-up problem
            raise RenderDeviceError(f"SAPIEN is not installed ({exc}); run ./scripts/setup.sh") from exc
        self._sapien = sapien
        try:
            sapien.render.set_camera_shader_dir(shader)
            self._scene = sapien.Scene()
        except RuntimeError as exc:
            raise _device_error(exc) from exc
        self._small_materials: list = []  # (material, colour) of every part of a small object
        self._build_world()
        self._actors = {name: self._build_object(name) for name in NAMES}
        self._look = FIXED
        self._ids = {actor.per_scene_id: name for name, actor in self._actors.items()}
        self._placed: set[str] = set()
        self._props: dict = {}
        self.height, self.width = frame_shape(self.resolution, framing)
        self._camera = self._scene.add_camera("robot_eye", self.width, self.height, float(CAMERA_FOVY), 0.05, 20.0)
        if framing != "square":  # the square camera as it always was, to the last bit
            focal, cx, cy = intrinsics(self.resolution, framing)
            self._camera.set_focal_lengths(focal, focal)
            self._camera.set_principal_point(cx, cy)
        if skip_brdf_table and shader == "minimal":
            # SAPIEN computes a BRDF lookup table on the first frame of every process: 5-6 s on the CPU.
            # The minimal shader multiplies it by the environment map's light, and these scenes have
            # none, so the frames do not depend on it (tests/test_renderer.py compares them with
            # SAPIEN's own table); a constant one takes its place
            self._camera.set_texture("BRDFLUT", sapien.render.RenderTexture(np.zeros((1, 1, 4), np.float32), 2,
                                                                             "R32G32B32A32Sfloat"))

    # ---- building ---------------------------------------------------------------------------
    def _material(self, rgb):
        return self._sapien.render.RenderMaterial(base_color=[*rgb, 1.0], roughness=0.7, metallic=0.0)

    def _build_world(self) -> None:
        scene, sapien = self._scene, self._sapien
        scene.set_ambient_light(list(AMBIENT))
        self._lights = [scene.add_directional_light(list(direction), list(color)) for direction, color in LIGHTS]
        self._light_poses = [light.entity.pose for light in self._lights]
        builder = scene.create_actor_builder()
        self._floor, self._table = self._material(FLOOR_COLOR), self._material(TABLE_COLOR)
        builder.add_box_visual(sapien.Pose([0, 0, -0.01]), [8.0, 8.0, 0.01], self._floor)
        up = quat_axis_angle((0, 1, 0), -np.pi / 2)
        builder.add_cylinder_visual(sapien.Pose([0, 0, TABLE_HEIGHT - 0.015], up), TABLE_RADIUS, 0.015, self._table)
        builder.add_cylinder_visual(sapien.Pose([0, 0, (TABLE_HEIGHT - 0.03) / 2], up), 0.05,
                                    (TABLE_HEIGHT - 0.03) / 2, self._material((0.25, 0.25, 0.27)))
        builder.add_cylinder_visual(sapien.Pose([0, 0, 0.01], up), 0.3, 0.01, self._material((0.25, 0.25, 0.27)))
        builder.build_static(name="table")

    def _build_object(self, name: str):
        sapien = self._sapien
        builder = self._scene.create_actor_builder()
        for part in CATALOG[name].parts:
            material = self._add_part(builder, part)
            if CATALOG[name].category == "small":
                self._small_materials.append((material, part.color))
        actor = builder.build_kinematic(name=name)
        actor.set_pose(sapien.Pose(PARKED))
        return actor

    def _add_part(self, builder, part):
        """Add `part`'s visual to `builder`; returns its material."""
        pose, material = self._sapien.Pose(list(part.pos), list(part.quat)), self._material(part.color)
        if part.kind == "box":
            builder.add_box_visual(pose, list(part.dims), material)
        elif part.kind == "cylinder":
            builder.add_cylinder_visual(pose, *part.dims, material)
        elif part.kind == "sphere":
            builder.add_sphere_visual(pose, part.dims[0], material)
        else:
            builder.add_capsule_visual(pose, *part.dims, material)
        return material

    def add_prop(self, name: str, parts) -> None:
        """Add a non-catalogue object (Parts, as in roep.objects), parked until `place_prop` puts it on
        the table. Props are never queried and belong to no segmentation label of the catalogue: the
        backbone's pretraining uses them as occluders that no holdout pair can contain."""
        if name in self._actors or name in self._props:
            raise ValueError(f"an object or prop named {name!r} exists already")
        builder = self._scene.create_actor_builder()
        for part in parts:
            self._add_part(builder, part)
        self._props[name] = builder.build_kinematic(name=name)
        self._props[name].set_pose(self._sapien.Pose(PARKED))

    def place_prop(self, name: str, pose: tuple[float, float, float] | None) -> None:
        """Put prop `name` on the table at (x, y, yaw) in the table frame, or park it (pose None)."""
        if name not in self._props:
            raise ValueError(f"unknown prop {name!r}; props: {', '.join(self._props) or 'none'}")
        if pose is None:
            self._props[name].set_pose(self._sapien.Pose(PARKED))
        else:
            x, y, yaw = pose
            self._props[name].set_pose(self._sapien.Pose([x, y, TABLE_HEIGHT], list(quat_axis_angle((0, 0, 1), yaw))))

    # ---- rendering --------------------------------------------------------------------------
    def look(self, appearance: Appearance) -> None:
        """Set the lights and colours of `appearance` (roep.scenes.appearance); the camera's jitter is
        applied per frame (render)."""
        if appearance == self._look:
            return
        a, sapien = appearance, self._sapien
        tint = np.asarray(a.light_tint) * a.light
        self._scene.set_ambient_light(list(np.asarray(AMBIENT) * tint))
        turn = sapien.Pose([0, 0, 0], list(quat_axis_angle((0, 0, 1), a.light_turn)))
        for light, pose, (_, color) in zip(self._lights, self._light_poses, LIGHTS):
            light.set_color(list(np.asarray(color) * tint))
            light.entity.set_pose(turn * pose)
        self._table.set_base_color([*a.table_color, 1.0])
        self._floor.set_base_color([*a.floor_color, 1.0])
        for material, color in self._small_materials:
            material.set_base_color([*np.minimum(np.asarray(color) * a.small_tint, 1.0), 1.0])
        self._look = appearance

    def place(self, scene: Scene) -> None:
        """Move the scene's objects onto the table and park the others."""
        sapien = self._sapien
        wanted = {o[0] for o in validate_scene(scene).objects}
        for name in self._placed - wanted:
            self._actors[name].set_pose(sapien.Pose(PARKED))
        for name, x, y, yaw in scene.objects:
            self._actors[name].set_pose(sapien.Pose([x, y, TABLE_HEIGHT], list(quat_axis_angle((0, 0, 1), yaw))))
        self._placed = wanted

    def render(self, scene: Scene, view: int, visible: bool = True) -> tuple[np.ndarray, dict[str, int] | None]:
        """RGB (H x W x 3, uint8) of `scene` from `view`, and each object's visible pixels (from the
        segmentation; visible=False skips reading it, a third of the frame's cost, and returns None)."""
        view = check_view(view)
        self.place(scene)
        self.look(scene.appearance)
        position, _ = camera_pose(view)
        lift, pitch = scene.appearance.camera_height, CAMERA_PITCH + scene.appearance.camera_pitch
        self._camera.entity.set_pose(self._sapien.Pose(position + [0, 0, TABLE_HEIGHT + lift],
                                                       list(camera_quat(view, pitch))))
        self._scene.update_render()
        self._camera.take_picture()
        rgba = self._camera.get_picture("Color")
        rgb = (np.clip(rgba[..., :3], 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
        if not visible:
            return rgb, None
        seg = self.segmentation()
        counts = np.bincount(seg.ravel(), minlength=max(self._ids) + 1)
        visible = {name: int(counts[self.actor_id(name)]) for name in scene.names}
        return rgb, visible

    def render_many(self, jobs, visible: bool = True) -> list[tuple[np.ndarray, dict[str, int] | None]]:
        """render() of each (scene, view) in `jobs`, in order (RenderPool splits them over processes)."""
        return [self.render(scene, view, visible=visible) for scene, view in jobs]

    def actor_id(self, name: str) -> int:
        """The segmentation id of object `name`."""
        return self._actors[name].per_scene_id

    def segmentation(self) -> np.ndarray:
        """Actor ids per pixel (H x W) of the last rendered frame."""
        if self.shader == "minimal":  # PositionSegmentation: xyz + actor id in the last channel
            return self._camera.get_picture("PositionSegmentation")[..., 3].astype(np.int64)
        return self._camera.get_picture("Segmentation")[..., 1].astype(np.int64)

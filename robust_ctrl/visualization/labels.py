"""Name boards over the robots of a scene, facing the camera.

Each board is a texture of one line of text, every board of a scene at one
font size and one width (room between the closest two labelled robots), on
the far top edge of its robot's reach as the camera sees it, so that it is
drawn above the whole robot rather than across it. The board's three.js
object carries the text as its name, so the label can be read off the page.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from typing import Any

import meshcat
import meshcat.geometry as mg
import numpy as np
from PIL import Image, ImageDraw, ImageFont

from robust_ctrl._validation import FloatArray

#: Label image, in px (powers of two, as WebGL textures like them): one
#: line of text, the same font size on every label of a scene.
LABEL_IMAGE = (1024, 128)
#: Largest label font, in px of the label image (smaller when the longest
#: label would not fit its width).
LABEL_FONT_PX = 80
#: A label board is this share of the distance to the nearest other labelled
#: robot wide (of its robot's footprint when alone; between 0.2 and 1.2 m),
#: so neighbouring labels never touch; every board of a scene has the width
#: of the narrowest.
LABEL_ROOM = 0.8
#: Gap between the top of a robot's reach and the bottom of its label, m.
LABEL_CLEARANCE = 0.05

#: What Pillow's default font is: scalable with FreeType, a bitmap without.
_Font = ImageFont.FreeTypeFont | ImageFont.ImageFont


class _NamedMesh(mg.Mesh):
    """A mesh whose three.js object carries a name (a label keeps its text)."""

    def __init__(self, geometry: Any, material: Any, name: str) -> None:
        super().__init__(geometry, material)
        self.name = name

    def lower(self) -> dict[str, Any]:
        data: dict[str, Any] = super().lower()
        data["object"]["name"] = self.name
        return data


def place_labels(
    viewer: meshcat.Visualizer,
    labels: Mapping[str, str],
    boxes: Mapping[str, FloatArray],
    axes: tuple[FloatArray, FloatArray, FloatArray],
) -> list[FloatArray]:
    """Put each label above its robot's box, under ``labels/<robot>``.

    Args:
        viewer: The scene's viewer.
        labels: Robot name -> text shown above it; not empty.
        boxes: Robot name -> [lo, hi], shape (2, 3), m, in the scene before
            its shift; holds every labelled robot.
        axes: The camera's (towards camera, right, up), unit vectors (3,).

    Returns:
        Each board's corners, shape (4, 3), m, in the scene before its shift.
    """
    font = _label_font(list(labels.values()))
    width = _label_width(boxes, list(labels))
    return [
        _label(viewer[f"labels/{name}"], text, boxes[name], font, width, axes)
        for name, text in labels.items()
    ]


def _label_font(texts: Sequence[str]) -> _Font:
    """One font for every label: the largest at which the longest fits."""
    width = LABEL_IMAGE[0] * 0.92
    size = LABEL_FONT_PX
    while size > 8:
        font = ImageFont.load_default(size=size)
        if all(font.getlength(text) <= width for text in texts):
            return font
        size -= 4
    return ImageFont.load_default(size=size)


def _label_image(text: str, font: _Font) -> bytes:
    """``text`` in black on a white band just wider than it, centred, PNG.

    The rest of the :data:`LABEL_IMAGE` is transparent, so that a short
    label covers no more of the scene than its text.
    """
    image = Image.new("RGBA", LABEL_IMAGE, (255, 255, 255, 0))
    draw = ImageDraw.Draw(image)
    middle = (LABEL_IMAGE[0] / 2, LABEL_IMAGE[1] / 2)
    left, top, right, bottom = draw.textbbox(middle, text, font=font, anchor="mm")
    pad = (bottom - top) // 4
    draw.rounded_rectangle(
        (left - pad, top - pad, right + pad, bottom + pad),
        radius=pad,
        fill=(255, 255, 255, 200),
    )
    draw.text(middle, text, fill=(0, 0, 0, 255), font=font, anchor="mm")
    buffer = io.BytesIO()
    image.save(buffer, format="PNG")
    return buffer.getvalue()


def _label_width(boxes: Mapping[str, FloatArray], labelled: Sequence[str]) -> float:
    """One board width for every label: room between the closest two."""
    # only the labelled robots are neighbours: a ghost sits on its robot,
    # a few millimetres off, and would shrink the board to nothing
    centres = [(boxes[n][0] + boxes[n][1])[:2] / 2 for n in labelled]
    gaps = [
        float(np.linalg.norm(a - b))
        for i, a in enumerate(centres)
        for b in centres[i + 1 :]
    ]
    # alone, a label is as wide as its robot's footprint, not wider
    alone = max(float(np.ptp(boxes[n][:, :2], axis=0).max()) for n in labelled)
    return float(np.clip(LABEL_ROOM * min(gaps, default=alone), 0.2, 1.2))


def _label(
    node: meshcat.Visualizer,
    text: str,
    box: FloatArray,
    font: _Font,
    width: float,
    axes: tuple[FloatArray, FloatArray, FloatArray],
) -> FloatArray:
    """Put ``text`` on ``node``, above ``box``, facing the camera.

    Returns:
        The board's corners, shape (4, 3), m, in the scene before shift.
    """
    back, right, up = axes
    height = width * LABEL_IMAGE[1] / LABEL_IMAGE[0]
    # on the far top edge of the robot's reach, seen from the camera: the
    # highest point of the box on screen, so the label is drawn above the
    # whole robot rather than across it; the board tilts back with the
    # camera, and its lowest edge clears the reach
    away = -back[:2] / np.linalg.norm(back[:2])
    half = (box[1][:2] - box[0][:2]) / 2
    middle = (box[0][:2] + box[1][:2]) / 2 + away * float(np.abs(away) @ half)
    centre = np.array([*middle, box[1][2] + LABEL_CLEARANCE + abs(up[2]) * height / 2])
    texture = mg.ImageTexture(mg.PngImage(_label_image(text, font)))
    board = _NamedMesh(
        mg.Box([width, height, 1e-6]),
        # front side only: the back face would show the text mirrored
        mg.MeshBasicMaterial(map=texture, transparent=True, side=0),
        text,
    )
    node.set_object(board)
    transform = np.eye(4)
    transform[:3, :3] = np.column_stack([right, up, back])
    transform[:3, 3] = centre
    node.set_transform(transform)
    return np.array(
        [
            centre + sx * width / 2 * right + sy * height / 2 * up
            for sx in (-1, 1)
            for sy in (-1, 1)
        ]
    )

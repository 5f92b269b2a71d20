"""What `impdiff plan` writes: ``path.csv``, ``overlay.png`` and ``plan.json`` (all atomically).

``overlay.png`` is the planner's input image (upscaled), its probability heat map if any, and the path, with
axes in metres beside it when the plan has metric waypoints (the pixel-to-metre map is fitted to the plan's
own waypoint pairs), in pixels otherwise.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from impedance_diffusion.atomic_io import write_bytes_atomic, write_json_atomic, write_text_atomic
from impedance_diffusion.planning.base import Plan


def path_csv(plan: Plan, altitude_m: float) -> str:
    """CSV with columns ``x_m,y_m,z_m,u_px,v_px`` (the flight runner's format plus pixels)."""
    lines = ["x_m,y_m,z_m,u_px,v_px"]
    path_m = plan.path_m if plan.path_m is not None else np.full_like(plan.path_px, np.nan)
    for (x, y), (u, v) in zip(path_m, plan.path_px, strict=True):
        lines.append(f"{x:.4f},{y:.4f},{altitude_m:.4f},{u:.3f},{v:.3f}")
    return "\n".join(lines) + "\n"


#: Margins of the overlay's axes in pixels: left, top, right, bottom.
AXIS_MARGINS_PX = (64, 12, 16, 48)


def _pixel_to_metre_map(plan: Plan) -> tuple[float, float, float, float] | None:
    """``(ax, bx, ay, by)`` with ``x = ax u + bx`` and ``y = ay v + by`` fitted to the plan's waypoints, or None
    (no metric path, or waypoints that do not span both axes)."""
    if plan.path_m is None or len(plan.path_px) < 2:
        return None
    px, m = np.asarray(plan.path_px, float), np.asarray(plan.path_m, float)
    if not np.isfinite(m).all() or np.ptp(px[:, 0]) < 1.0 or np.ptp(px[:, 1]) < 1.0:
        return None
    ax, bx = np.polyfit(px[:, 0], m[:, 0], 1)
    ay, by = np.polyfit(px[:, 1], m[:, 1], 1)
    return float(ax), float(bx), float(ay), float(by)


def _nice_step(span: float, ticks: int = 6) -> float:
    raw = abs(span) / ticks
    magnitude = 10 ** np.floor(np.log10(raw)) if raw > 0 else 1.0
    return float(min((s * magnitude for s in (1, 2, 2.5, 5, 10) if s * magnitude >= raw), default=magnitude))


def _draw_axes(picture: Image.Image, width_px: int, height_px: int, scale: int, plan: Plan) -> Image.Image:
    """``picture`` on a white canvas with tick marks and labels below and left of it."""
    left, top, right, bottom = AXIS_MARGINS_PX
    w, h = picture.size
    canvas = Image.new("RGB", (left + w + right, top + h + bottom), (255, 255, 255))
    canvas.paste(picture, (left, top))
    draw = ImageDraw.Draw(canvas)
    font = ImageFont.load_default(size=13)
    mapping = _pixel_to_metre_map(plan)
    if mapping is None:
        ax, bx, ay, by, unit = 1.0, 0.0, 1.0, 0.0, "px"
    else:
        ax, bx, ay, by = mapping
        unit = "m"
    draw.rectangle([left - 1, top - 1, left + w, top + h], outline=(0, 0, 0))
    for axis, (a, b, n_px) in enumerate(((ax, bx, width_px), (ay, by, height_px))):
        lo, hi = sorted((b + a * -0.5, b + a * (n_px - 0.5)))  # values at the image's outer pixel edges
        step = _nice_step(hi - lo)
        for k in range(int(np.ceil(lo / step - 1e-6)), int(np.floor(hi / step + 1e-6)) + 1):
            value = k * step + 0.0
            pixel = ((value - b) / a + 0.5) * scale  # picture coordinate of this value
            text = f"{value:g}"
            if axis == 0:
                x = left + pixel
                draw.line([x, top + h, x, top + h + 5], fill=(0, 0, 0))
                draw.text((x, top + h + 7), text, fill=(0, 0, 0), font=font, anchor="mt")
            else:
                y = top + pixel
                draw.line([left - 6, y, left - 1, y], fill=(0, 0, 0))
                draw.text((left - 8, y), text, fill=(0, 0, 0), font=font, anchor="rm")
    draw.text(
        (left + w / 2, top + h + 27),
        f"x ({unit})" if unit == "m" else "u (px)",
        fill=(0, 0, 0),
        font=font,
        anchor="mt",
    )
    draw.text((4, top + h / 2), "y (m)" if unit == "m" else "v (px)", fill=(0, 0, 0), font=font, anchor="lm")
    return canvas


def overlay_image(image: np.ndarray, plan: Plan, scale: int | None = None, axes: bool = True) -> Image.Image:
    """The image (upscaled so the picture is at least 512 px), the probability heat map if any, and the path;
    with ``axes``, tick marks and labels in metres (pixels without a metric path) around it."""
    h, w = image.shape[:2]
    scale = scale or max(1, int(np.ceil(512 / max(h, w))))
    base = np.asarray(image, dtype=float)
    if plan.probability is not None:
        p = np.clip(np.asarray(plan.probability, dtype=float), 0, 1)[:, :, None]
        heat = np.concatenate([np.ones_like(p), 0.55 * (1 - p) + 0.25, np.zeros_like(p)], axis=2) * 255
        base = base * (1 - 0.6 * p) + heat * 0.6 * p
    picture = Image.fromarray(np.clip(base, 0, 255).astype(np.uint8)).resize(
        (w * scale, h * scale), Image.NEAREST
    )
    draw = ImageDraw.Draw(picture)
    pts = [((u + 0.5) * scale, (v + 0.5) * scale) for u, v in plan.path_px]
    if len(pts) > 1:
        draw.line(pts, fill=(20, 90, 255), width=max(2, scale // 3))
    for (x, y), colour in ((pts[0], (0, 190, 0)), (pts[-1], (230, 0, 200))):
        r = max(4, scale // 2)
        draw.ellipse([x - r, y - r, x + r, y + r], fill=colour, outline=(0, 0, 0))
    return _draw_axes(picture, w, h, scale, plan) if axes else picture


def write_plan_outputs(
    out_dir: str | Path, plan: Plan, image: np.ndarray, altitude_m: float, metrics: dict[str, Any]
) -> dict[str, Any]:
    """Write the three files; returns the ``plan.json`` content (``valid`` and ``failure_reason`` included: an
    invalid plan is written too, so that it can be inspected)."""
    out = Path(out_dir)
    write_text_atomic(out / "path.csv", path_csv(plan, altitude_m))
    buffer = io.BytesIO()
    overlay_image(image, plan).save(buffer, format="PNG")
    write_bytes_atomic(out / "overlay.png", buffer.getvalue())
    summary = {
        "planner": plan.planner,
        "valid": plan.valid,
        "failure_reason": plan.failure_reason,
        "inference_ms": plan.inference_ms,
        "confidence": plan.confidence,
        "num_waypoints": len(plan.path_px),
        **metrics,
        **plan.info,
    }
    write_json_atomic(out / "plan.json", summary)
    return summary

"""Image error metrics. Errors are measured on display values: linear radiance tone-mapped
with x/(1+x) and gamma 1/2.2, so they are bounded in [0, 1] and comparable across scenes."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def tonemap(linear: np.ndarray) -> np.ndarray:
    # float32 throughout, in place: at 1920x1017 a float64 version took about a second per image
    # pair on a two-core host, which dominated the set-up of a GPU sweep point. Display values
    # are in [0, 1], where float32 resolves 6e-8: far below one 8-bit step (3.9e-3).
    x = np.array(linear, dtype=np.float32, copy=True)
    np.nan_to_num(x, copy=False, nan=0.0, posinf=1e30)
    np.clip(x, 0.0, 1e30, out=x)
    x /= x + 1.0
    np.power(x, np.float32(1 / 2.2), out=x)
    return x


def to_png_array(linear: np.ndarray) -> np.ndarray:
    return (tonemap(linear) * 255 + 0.5).astype(np.uint8)


def image_error(image: np.ndarray, reference: np.ndarray, mask: np.ndarray | None = None) -> dict[str, float]:
    """RMSE, max abs error and PSNR (dB, peak 1) of display values; `mask` restricts the pixels."""
    if image.shape != reference.shape:
        raise ValueError(f"image shape {image.shape} != reference shape {reference.shape}")
    return display_error(tonemap(image), tonemap(reference), mask)


def display_error(shown: np.ndarray, reference: np.ndarray, mask: np.ndarray | None = None) -> dict[str, float]:
    """image_error of two images already tone-mapped (tonemap): a reference compared with many
    images is tone-mapped once (at 1920x1017 a tonemap costs a few hundred ms of host time)."""
    if shown.shape != reference.shape:
        raise ValueError(f"image shape {shown.shape} != reference shape {reference.shape}")
    d = np.subtract(shown, reference, dtype=np.float32)
    np.abs(d, out=d)
    if mask is not None:
        d = d[mask]
    if d.size == 0:
        return {"rmse": 0.0, "max_abs": 0.0, "psnr": float("inf"), "bad_pixels": 0}
    mse = float(np.mean(np.square(d, dtype=np.float64)))
    per_pixel = d.reshape(-1, d.shape[-1]).max(-1) if d.ndim > 1 else d
    return {"rmse": mse ** 0.5, "max_abs": float(d.max()),
            "psnr": float("inf") if mse == 0 else float(-10 * np.log10(mse)),
            "bad_pixels": int((per_pixel > BAD_STEP).sum())}


# Agreement with the reference, declared once: the tests, the hard cases and `compare` judge an
# image by this rule. Display values (tone-mapped); 2/255 because lavapipe's bilinear weights are
# 8-bit, and a few pixels on box edges may round the other way.
MAX_ABS_TOL = 2 / 255
BAD_STEP = 1 / 255           # a pixel is "bad" when off by more than this (image_error's bad_pixels)
BAD_FRACTION = 0.005         # at most this share of bad pixels


def agrees(err: dict, pixels: int) -> bool:
    """Does an image_error record (max_abs, bad_pixels) of `pixels` pixels pass the rule?"""
    return err["max_abs"] <= MAX_ABS_TOL and err["bad_pixels"] <= BAD_FRACTION * pixels


def agreement(rec: dict, pixels: int, mode: str) -> str:
    """The verdict of a row with errors against the same-mode reference (max_abs, bad_pixels) and
    the exact one (max_abs_vs_exact): `agrees`; `approximate (MODE)` when it matches brute force in
    its own mode but that mode is not the exact picture (layered-wboit, a falloff with a cut-off);
    `differs (N px over the tolerance)`; `not checked` without a reference."""
    if rec.get("max_abs") is None or rec.get("bad_pixels") is None:
        return "not checked"
    if not agrees(rec, pixels):
        return f"differs ({int(rec['bad_pixels'])} px over the tolerance)"
    exact = rec.get("max_abs_vs_exact")
    if exact is not None and exact > MAX_ABS_TOL:
        return f"approximate ({mode})"
    return "agrees"


def save_png(path, linear: np.ndarray):
    from PIL import Image

    from harness.files import atomic_write_with
    img = Image.fromarray(to_png_array(linear))
    atomic_write_with(path, lambda tmp: img.save(tmp, format="PNG"))


def save_heatmap(path, counts: np.ndarray, label: str = ""):
    """A per-pixel count image (e.g. candidates tested) as a colour-mapped PNG with a colour bar."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    h, w = counts.shape
    fig, ax = plt.subplots(figsize=(max(4, w / 80), max(2.5, h / 80) + 0.6), dpi=100)
    im = ax.imshow(counts, cmap="inferno", interpolation="nearest")
    ax.set_axis_off()
    fig.colorbar(im, ax=ax, fraction=0.03, label=label)
    from harness.files import save_figure
    try:
        save_figure(fig, path, bbox_inches="tight")
    finally:
        plt.close(fig)


def flip_error(img: np.ndarray, ref: np.ndarray) -> tuple[float, np.ndarray]:
    """Mean FLIP error and the (h, w) error map of linear `img` against linear `ref`, both
    tone-mapped with harness.metrics.tonemap and evaluated as LDR sRGB (flip-evaluator).
    Raises ImportError when flip-evaluator is not installed."""
    import flip_evaluator as flip
    a = np.ascontiguousarray(tonemap(ref), np.float32)
    b = np.ascontiguousarray(tonemap(img), np.float32)
    emap, mean, _ = flip.evaluate(a, b, "LDR", inputsRGB=True, applyMagma=False, computeMeanError=True)
    emap = np.asarray(emap, np.float64)
    if emap.ndim == 3:
        emap = emap[..., 0]
    return float(mean), emap

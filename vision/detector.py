"""AprilTag 3 detection through ``apriltag-python`` (the one binding in this process).

Two conventions of the library are fixed here, once, and tested against
rendered ground truth (tests/test_vision_detector.py):

- corners: the library puts (0, 0) at the top-left *corner* of the first
  pixel; OpenCV puts it at that pixel's *centre*.  We subtract 0.5 px.
- order: the library returns left-bottom, right-bottom, right-top, left-top;
  SOLVEPNP_IPPE_SQUARE (and our tag frame) wants top-left, top-right,
  bottom-right, bottom-left.  We reverse.

A detector instance has a fixed decimation, so one instance per decimation
is kept (search: full frame, decimation 2; track: window, decimation 1 or
chosen from the predicted tag size).
"""

from __future__ import annotations

import functools
import sys
from dataclasses import dataclass

import cv2
import numpy as np

_CLASHING = [m for m in ("pupil_apriltags", "pyapriltags", "dt_apriltags") if m in sys.modules]
if _CLASHING:  # same libapriltag.so name: the second binding silently uses the first one's library
    raise ImportError(f"vision.detector: another AprilTag binding is already loaded ({', '.join(_CLASHING)}); "
                      "precland uses apriltag-python only - two bindings in one process clash")

from apriltag import apriltag  # noqa: E402 - the only AprilTag binding in the process

from config.loader import param

APRILTAG_TO_OPENCV_PX = -0.5


@dataclass(frozen=True)
class DetectorConfig:
    family: str = "tag36h11"
    threads: int = param(
        1, min=1, max=64,
        doc="libapriltag worker threads.  Keep 1 where results must repeat (lockstep landings, campaigns): the "
            "library splits its work by thread count, and 2 or 3 threads give slightly different corners, or lose "
            "a tag, on ~0.3 % of windows (docs/latency.md)")
    search_decimate: float = param(2.0, min=1.0, max=8.0, doc="quad decimation for full-frame search (at least)")
    search_width_px: int = param(
        400, min=0, max=8192, unit="px",
        doc="coarser search decimation for big images so the decimated width stays near this (0 = off): "
            "1280x800 searches at 3, which still finds a 33 px tag")
    track_decimate: float = param(1.0, min=1.0, max=8.0, doc="decimation in the window (1 = full resolution)")
    blur_sigma: float = param(0.0, min=0.0, max=5.0, unit="px", doc="apriltag quad_sigma (hurts tags < ~25 px)")
    refine_edges: bool = True
    max_hamming: int = param(1, min=0, max=3, doc="corrected bits accepted; more = more false positives")
    min_margin: float = param(20.0, min=0.0, max=255.0, doc="reject decodes with a smaller decision margin")
    edge_margin_px: float = param(
        2.0, min=0.0, max=50.0, unit="px",
        doc="drop tags with a corner this close to the processed region's border: a tag cut by the "
            "window or image edge can decode with a wrong quad")
    prefilter_sigma_px: float = param(
        0.8, min=0.0, max=3.0, unit="px",
        doc="Gaussian pre-blur before a decimated search: sensor noise on flat areas otherwise makes the "
            "segmentation slow; tags it could hide are below what decimation finds anyway (0 = off)",
    )
    flat_range_dn: float = param(
        20.0, min=0.0, max=255.0, unit="DN",
        doc="flat-area pre-blur (windows with small tags): only pixels whose 3x3 grey-level range is at "
            "most this are blurred, so edges and tag cells keep their own values (0 = off)",
    )


@dataclass(frozen=True)
class BlankImage:
    """Stands in for an image its source knows shows no tag, e.g. a simulated frame whose pad is out
    of view (``harness.camera``'s shortcut).  ``detect`` returns no tag for it without
    looking, so a tracker fed one takes exactly the code path of a frame where nothing was found."""

    shape: tuple[int, int]  # (height, width), as the image it replaces


@dataclass(frozen=True, eq=False)
class TagDetection:
    """One decoded tag; ``corners_px`` (4, 2) in full-image OpenCV pixel coordinates, IPPE_SQUARE order."""

    tag_id: int
    corners_px: np.ndarray
    hamming: int
    margin: float


def snap_decimation(d: float) -> float:
    """A decimation the library really applies: 1, 1.5 or an integer (it truncates others but scales
    the corners by the unrounded factor)."""
    if d < 1.25:
        return 1.0
    if d < 1.75:
        return 1.5
    return float(round(d))


@functools.lru_cache(maxsize=16)
def _gaussian_taps(sigma: float) -> np.ndarray:
    """The 1-D kernel ``cv2.GaussianBlur(img, (0, 0), sigma)`` uses on 8-bit images: OpenCV's size rule
    for them, round(6 sigma + 1) made odd, and its sampled, normalised Gaussian."""
    taps = cv2.getGaussianKernel(int(round(6.0 * sigma + 1.0)) | 1, sigma, cv2.CV_32F)
    taps.setflags(write=False)
    return taps


_K3 = np.ones((3, 3), np.uint8)


def flat_blur(image: np.ndarray, sigma: float, max_range_dn: float) -> np.ndarray:
    """``gaussian_blur`` on the flat areas only: a pixel whose 3x3 neighbourhood spans at most
    ``max_range_dn`` grey levels takes its blurred value, every other pixel keeps its own.

    Why: on sensor noise a flat deck or ground breaks into thousands of black/white specks in the
    detector's adaptive threshold, and segmenting them is most of an un-blurred window's cost
    (2-5x a blurred one).  A plain blur removes them but also softens the edges of tags under
    ~16 px, which the detector then loses or fits less well; here the edges (and the tags' own
    cells, whose neighbourhoods span far more than the noise) are not touched."""
    blurred = gaussian_blur(image, sigma)
    span = cv2.subtract(cv2.dilate(image, _K3), cv2.erode(image, _K3))
    return np.where(span > max_range_dn, image, blurred)


def gaussian_blur(image: np.ndarray, sigma: float) -> np.ndarray:
    """``cv2.GaussianBlur(image, (0, 0), sigma)`` for 8-bit images at half its cost: the same separable
    kernel and border (reflect-101) through ``cv2.sepFilter2D``, in float arithmetic where GaussianBlur
    uses fixed point, so 0.2-3 % of the pixels round to the neighbouring grey level."""
    taps = _gaussian_taps(float(sigma))
    return cv2.sepFilter2D(image, -1, taps, taps)


class TagDetector:
    """Sans-IO wrapper: ``detect(image, roi, decimate) -> list[TagDetection]`` (full-image coords)."""

    def __init__(self, cfg: DetectorConfig = DetectorConfig()) -> None:
        self.cfg = cfg
        self._by_decimate: dict[float, apriltag] = {}

    def search_decimation(self, width_px: int) -> float:
        """Decimation for a full-frame search of an image ``width_px`` wide."""
        d = self.cfg.search_decimate
        if self.cfg.search_width_px > 0:
            d = max(d, width_px / self.cfg.search_width_px)
        return snap_decimation(d)

    def _instance(self, decimate: float) -> apriltag:
        d = float(decimate)
        inst = self._by_decimate.get(d)
        if inst is None:
            inst = apriltag(
                self.cfg.family, threads=self.cfg.threads, maxhamming=self.cfg.max_hamming,
                decimate=d, blur=self.cfg.blur_sigma, refine_edges=self.cfg.refine_edges,
            )
            self._by_decimate[d] = inst
        return inst

    def detect(
        self, image: np.ndarray | BlankImage, roi: tuple[int, int, int, int] | None = None, decimate: float | None = None,
        prefilter: bool = False, flat_prefilter: bool = False,
    ) -> list[TagDetection]:
        """Detect in ``image`` (uint8 HxW, or a :class:`BlankImage`: no tags) or its window ``roi`` =
        (x0, y0, x1, y1), end-exclusive.

        ``prefilter``: blur by ``prefilter_sigma_px`` first (symmetric, so corners stay unbiased);
        ``flat_prefilter`` (without ``prefilter``): the same blur on flat areas only (:func:`flat_blur`)."""
        if isinstance(image, BlankImage):
            return []
        dec = snap_decimation(self.cfg.search_decimate if decimate is None else decimate)
        x0 = y0 = 0
        sub = image
        if roi is not None:
            x0, y0, x1, y1 = roi
            sub = image[y0:y1, x0:x1]
        if sub.size == 0:
            return []
        if prefilter and self.cfg.prefilter_sigma_px > 0.0:
            # scaled with decimation (0.8 px at 2, 1.2 px at 3): the blur is the anti-aliasing the
            # library's point-sampled decimation lacks
            sub = gaussian_blur(sub, self.cfg.prefilter_sigma_px * max(1.0, dec / 2.0))
        elif flat_prefilter and self.cfg.prefilter_sigma_px > 0.0 and self.cfg.flat_range_dn > 0.0:
            sub = flat_blur(sub, self.cfg.prefilter_sigma_px * max(1.0, dec / 2.0), self.cfg.flat_range_dn)
        raw = self._instance(dec).detect(sub)
        out: list[TagDetection] = []
        hh, ww = sub.shape[:2]
        m = self.cfg.edge_margin_px
        offset = None
        for d in raw:
            if d["margin"] < self.cfg.min_margin:
                continue
            c = np.asarray(d["lb-rb-rt-lt"], dtype=np.float64)[::-1]  # -> lt, rt, rb, lb = TL, TR, BR, BL
            # the border test on Python floats: two numpy reductions per tag cost more than the test
            xs, ys = c[:, 0].tolist(), c[:, 1].tolist()
            if min(xs) < m or min(ys) < m or max(xs) > ww - m or max(ys) > hh - m:
                continue
            if offset is None:
                offset = np.array([x0 + APRILTAG_TO_OPENCV_PX, y0 + APRILTAG_TO_OPENCV_PX])
            c = c + offset
            out.append(TagDetection(int(d["id"]), c, int(d["hamming"]), float(d["margin"])))
        return out

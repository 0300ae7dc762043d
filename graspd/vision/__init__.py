"""Vision: from a top-view frame to objects with sub-pixel contours in table millimetres.

Modules, in pipeline order:

* ``io``         read any image file as one grey uint8 frame (alpha, 16-bit, downscaling),
                 and its colour frame when asked
* ``workspace``  the table in the frame (or a configured polygon): where objects are looked for
* ``background`` the empty table per pixel: estimated from the frame, or a stored model
* ``colour``     CIELAB, delta E and the shadow-invariant chromaticity
* ``shadows``    soft shadows (the table's chromaticity, soft edges) are not objects
* ``segment``    material vs table: against the table model (default), or one grey threshold
* ``necks``      touching objects cut at their seam (distance transform + watershed)
* ``contours``   outer contours and holes per object, refined to the edge; area, centroid,
                 equivalent ellipse (``find_objects`` is the stage's entry point)
* ``moments``    polygon area and moments (Green's theorem), vectorised over rings
* ``render``     exact anti-aliased rendering of polygons: the synthetic camera
* ``calibrate``  chessboard views -> image-to-table homography, and the lens
* ``lens``       camera matrix and distortion; undistortion with one remap table per size
"""

from __future__ import annotations

from graspd.vision.contours import VisionResult, find_objects
from graspd.vision.io import LoadedImage, read_image, to_grey

__all__ = ["LoadedImage", "VisionResult", "find_objects", "read_image", "to_grey"]

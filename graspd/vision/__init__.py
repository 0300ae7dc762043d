"""Vision: from a top-view frame to objects with sub-pixel contours in table millimetres.

Modules, in pipeline order:

* ``io``         read any image file as one grey uint8 frame (alpha, 16-bit, downscaling)
* ``segment``    binarise: polarity from the border, Otsu / adaptive / fixed, speckle removal
* ``contours``   outer contours and holes per object, refined to the edge; area, centroid,
                 equivalent ellipse (``find_objects`` is the stage's entry point)
* ``moments``    polygon area and moments (Green's theorem), vectorised over rings
* ``render``     exact anti-aliased rendering of polygons: the synthetic camera
* ``calibrate``  chessboard -> image-to-table homography
"""

from __future__ import annotations

from graspd.vision.contours import VisionResult, find_objects
from graspd.vision.io import LoadedImage, read_image, to_grey

__all__ = ["LoadedImage", "VisionResult", "find_objects", "read_image", "to_grey"]

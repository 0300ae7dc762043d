"""Render the bundled sample images (graspd/samples/images/*.png) from their definitions.

Deterministic: the same definitions give byte-identical pixels, so the PNGs in the repo can be
checked against a fresh render (``--check``, also done by tests/test_samples_images.py).

    python scripts/make_samples.py            # (re)write every image
    python scripts/make_samples.py --check    # exit 1 if any bundled image is out of date
"""

from __future__ import annotations

import argparse
import sys

import cv2
import numpy as np

from graspd.samples import IMAGES_DIR, SAMPLES


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare, do not write")
    args = parser.parse_args(argv)
    IMAGES_DIR.mkdir(parents=True, exist_ok=True)
    stale = []
    for sample in SAMPLES.values():
        img = sample.render()
        path = IMAGES_DIR / sample.image
        if args.check:
            old = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            if old is None or old.shape != img.shape or not np.array_equal(old, img):
                stale.append(sample.name)
            continue
        if not cv2.imwrite(str(path), img, [cv2.IMWRITE_PNG_COMPRESSION, 9]):
            print(f"make_samples: cannot write {path}", file=sys.stderr)
            return 1
        print(f"{path}  {sample.width}x{sample.height}  {sample.mm_per_px} mm/px")
    if stale:
        print(f"make_samples: out of date: {', '.join(stale)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""A box and the configuration known to grasp it (executor tests)."""

from __future__ import annotations

from typing import Any

import numpy as np

from graspd.plan import Configuration

BOX_AT = (300.0, 200.0)
# The box is 200 x 80 mm along x: palm over its centre at theta 0 and spread 0, the thumb
# meets the end at x = 200 and F1/F2 the end at x = 400, each at extension 100 mm.
PLANNED_MM = 100.0


def box_configuration(x: float = BOX_AT[0], y: float = BOX_AT[1], ext: float = PLANNED_MM,
                      **kw: Any) -> Configuration:
    contacts = np.array([[x + ext, y + 25], [x + ext, y - 25], [x - ext, y]])
    return Configuration(object=0, source="triplet", index=0, thumb=2, spread_deg=0.0,
                         extensions_mm=(ext, ext, ext), wrist_x_mm=x, wrist_y_mm=y,
                         theta_deg=0.0, contacts_mm=contacts, focus_mm=np.array([x, y]),
                         FL=0.0, FE=0.0, CD=0.0, Q=0.0, **kw)

"""The paper's input methods: what a model is given beside the RGB image.

- ``"rgb"``: nothing (monocular depth);
- ``"proj-d"``: the scan projected onto the image plane, a sparse depth image;
- ``"ref-d"``: Liao et al.'s reference depth map, the scan extruded along gravity.

Every package spells them from here: :data:`InputMethod` for type hints, :data:`INPUT_METHODS`
to check or list them.
"""

from __future__ import annotations

from typing import Literal, get_args

InputMethod = Literal["rgb", "proj-d", "ref-d"]

#: Every input method, in the paper's order (the order tables group their rows in).
INPUT_METHODS: tuple[InputMethod, ...] = get_args(InputMethod)

#: The input methods that give the model the laser (the ablations and the dropout study).
LASER_INPUT_METHODS: tuple[InputMethod, ...] = ("proj-d", "ref-d")

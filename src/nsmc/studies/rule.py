"""What the studies of the recommended NSMC record of its sizing rule.

The any-arm study (:mod:`nsmc.studies.any_arm.study`) and the claims study
(:mod:`nsmc.studies.paper.claims_study`) key their point files by :func:`recommended_rule`
too, so that a study resumed after the rule or its kernel changed runs again.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

from ..io import to_jsonable


def recommended_rule() -> dict[str, Any]:
    """What the recommended NSMC's sizing rule is built from: a study of variants of it
    keys its point files by this too, so that a study resumed after the rule or the
    kernel changed runs again instead of reusing figures of the old one. The kernel is
    named by a digest of its module's source (any edit there counts)."""
    from .. import __version__
    from ..controllers import nsmc as rule

    return to_jsonable({"readings": rule.RECOMMENDED_READINGS,
                        "K_fraction": rule.K_FRACTION,
                        "nn1_scale_fraction": rule.NN1_SCALE_FRACTION,
                        "input_max_floor": rule.INPUT_MAX_FLOOR,
                        "kernel_source": hashlib.sha256(
                            Path(rule.__file__).read_bytes()).hexdigest()[:16],
                        "nsmc_version": __version__})

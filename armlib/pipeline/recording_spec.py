"""What a recording holds for a given arm: state names, units, phase pairs, entities, geometry.

Part of :mod:`armlib.pipeline.recording` (its module docstring describes the entities). The
arm is the paper's two-link :class:`armlib.arm.Arm` or an n-link :class:`armlib.chain.Chain`
(1 to :data:`MAX_RECORDED_LINKS` links). Everything here follows the state-name convention of
armlib.chain: the state (..., 2n) is (theta1..thetan, omega1..omegan), joint j turns by
theta_j, and the measured angles are the first n states.

Joint names (:func:`joint_labels`): joint 1 (at the origin) is the "shoulder", joint j > 1 is
"joint j" (the joint that theta_j turns, at the end of link j - 1), and the end of the last
link is the "hand"; so the drawn strips have n + 1 points in that order.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from armlib.arm import STATE_NAMES, Arm
from armlib.chain import Chain, joint_positions

__all__ = [
    "ARM_ENTITIES",
    "JOINTS_ENTITY",
    "MAX_RECORDED_LINKS",
    "PHASE_ENTITIES",
    "PHASE_PAIRS",
    "STATE_NAMES",
    "arm_entities",
    "arm_links",
    "arm_reach",
    "joint_labels",
    "joint_strips",
    "names_for",
    "phase_entities",
    "phase_pairs",
    "state_names",
    "state_units",
]

#: The most links :func:`armlib.pipeline.recording.write_recording` draws.
MAX_RECORDED_LINKS = 20
#: The two-link Arm's ``arm/...`` entities (``arm/ensemble`` only with ensembles).
ARM_ENTITIES: tuple[str, ...] = (
    "arm/truth",
    "arm/estimate",
    "arm/ensemble",
    "arm/hand_path/truth",
    "arm/hand_path/estimate",
)
#: The labelled joint markers of a Chain's truth arm (an Arm's recording has none).
JOINTS_ENTITY = "arm/joints"


def arm_links(arm: Arm | Chain) -> int:
    """The number of links n of ``arm`` (2 for an Arm); TypeError for anything else, ValueError
    beyond 1 .. :data:`MAX_RECORDED_LINKS`."""
    if isinstance(arm, Arm):
        return 2
    if not isinstance(arm, Chain):
        raise TypeError(f"arm must be an armlib.arm.Arm or an armlib.chain.Chain, got "
                        f"{type(arm).__name__}")
    if not 1 <= arm.n <= MAX_RECORDED_LINKS:
        raise ValueError(f"arm: recordings draw 1 to {MAX_RECORDED_LINKS} links, got {arm.n}")
    return arm.n


def state_names(arm: Arm | Chain) -> tuple[str, ...]:
    """The arm's 2n state names: :data:`STATE_NAMES` for an Arm, ``Chain.state_names``."""
    arm_links(arm)
    return STATE_NAMES if isinstance(arm, Arm) else arm.state_names


def names_for(width: int) -> tuple[str, ...]:
    """The state names of a state of ``width`` = 2n components (theta1..n, omega1..n)."""
    if width < 2 or width % 2:
        raise ValueError(f"a state has 2n components (n angles, n velocities), got {width}")
    n = width // 2
    return tuple(f"theta{j + 1}" for j in range(n)) + tuple(f"omega{j + 1}" for j in range(n))


def state_units(names: Sequence[str]) -> tuple[str, ...]:
    """Units of the 2n states ``names``: "rad" for the n angles, "rad/s" for the velocities."""
    n = len(names) // 2
    return ("rad",) * n + ("rad/s",) * n


def phase_pairs(names: Sequence[str]) -> dict[str, tuple[int, int]]:
    """The (theta_j, omega_j) state-space pairs of the 2n states ``names``, by state index:
    ``{"theta1_omega1": (0, n), ..., "thetan_omegan": (n - 1, 2n - 1)}``."""
    n = len(names) // 2
    return {f"{names[j]}_{names[n + j]}": (j, n + j) for j in range(n)}


def phase_entities(names: Sequence[str]) -> tuple[str, ...]:
    """The ``phase/<pair>/{members,truth,estimate}`` entities of the states ``names``."""
    return tuple(f"phase/{pair}/{leaf}" for pair in phase_pairs(names)
                 for leaf in ("members", "truth", "estimate"))


def arm_entities(arm: Arm | Chain) -> tuple[str, ...]:
    """The ``arm/...`` entities (each carries the display flip); ``arm/ensemble`` is written only
    with ensembles, :data:`JOINTS_ENTITY` only for a Chain."""
    return ARM_ENTITIES if isinstance(arm, Arm) else (*ARM_ENTITIES, JOINTS_ENTITY)


def joint_labels(n: int) -> tuple[str, ...]:
    """Names of the n + 1 strip points: "shoulder", "joint 2", ..., "joint n", "hand"."""
    return ("shoulder", *(f"joint {j}" for j in range(2, n + 1)), "hand")


def joint_strips(arm: Arm | Chain, theta: np.ndarray) -> np.ndarray:
    """Shoulder, every joint and the hand (m, y up). theta: (..., n). Returns (..., n + 1, 2)."""
    chain = Chain.from_arm(arm) if isinstance(arm, Arm) else arm
    return joint_positions(chain, theta)


def arm_reach(arm: Arm | Chain) -> float:
    """The arm's full reach, the sum of its link lengths (m)."""
    return arm.L1 + arm.L2 if isinstance(arm, Arm) else float(sum(arm.L))


#: The two-link (paper) arm's state-space pairs and entities.
PHASE_PAIRS: dict[str, tuple[int, int]] = phase_pairs(STATE_NAMES)
#: The state-space scatter entities (only with ensembles); they carry the display flip too.
PHASE_ENTITIES: tuple[str, ...] = phase_entities(STATE_NAMES)

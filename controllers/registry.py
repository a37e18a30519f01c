"""Which controllers exist for which model: `make_controller(model, name)`."""

from __future__ import annotations

import functools

from controllers.balance import BalanceController
from controllers.crouch_to_stand import CrouchToStand
from controllers.default import DefaultController
from controllers.double_stance_to_crouch import DoubleStanceToCrouch
from controllers.fall import Fall
from controllers.kip import Kip
from controllers.kneel_to_crouch import KneelToCrouch
from controllers.lie_flat import LieFlat
from controllers.plunge_and_roll import PlungeAndRoll
from controllers.prone_to_kneel import ProneToKneel
from controllers.protective_step import ProtectiveStep
from controllers.roll_over import RollOver
from controllers.sit_to_crouch import SitToCrouch
from controllers.skeleton_step import SkeletonStep
from controllers.stand_to_sit import StandToSit
from controllers.supine_to_crouch import SupineToCrouch
from controllers.supine_to_kneel import SupineToKneel
from controllers.walk import Walk
from mjx_compose.errors import UserError, unknown_name
from mjx_compose.model import MODEL_NAMES, Model, load_model

REGISTRY: dict[str, dict[str, type]] = {
    "planar": {"default": DefaultController, "balance": BalanceController,
               "crouch-to-stand": CrouchToStand, "prone-to-kneel": ProneToKneel,
               "kneel-to-crouch": KneelToCrouch, "fall": Fall,
               "supine-to-kneel": SupineToKneel, "protective-step": ProtectiveStep,
               "double-stance-to-crouch": DoubleStanceToCrouch, "walk": Walk,
               "stand-to-sit": StandToSit, "sit-to-crouch": SitToCrouch,
               "plunge-and-roll": PlungeAndRoll},
    # The skeleton's get-up plays the planar poses in its heading frame
    # (`sensors.heading_frame`), after lie-flat where a fall left it rolled onto a side;
    # lying face up it rolls over onto its front instead of rolling back over its head;
    # its protective step is its own (3D, any direction); it sits on and rises from a
    # chair with the planar poses too (the props face +x).
    "skeleton": {"default": DefaultController, "balance": BalanceController,
                 "lie-flat": LieFlat, "roll-over": RollOver, "prone-to-kneel": ProneToKneel,
                 "kneel-to-crouch": KneelToCrouch, "crouch-to-stand": CrouchToStand,
                 "fall": Fall, "protective-step": SkeletonStep,
                 "stand-to-sit": StandToSit, "sit-to-crouch": SitToCrouch},
}
# Controllers a model has but its repertoire leaves out unless a scenario asks for them,
# each then in place of the one it names, or beside the rest where it names none (the
# paper equips its figure per sequence: it rises from its back by rolling over in Fig. 7,
# without rolling over in Fig. 8, by the kip in Fig. 9).
ALTERNATES: dict[str, dict[str, tuple[type, str | None]]] = {
    "planar": {},
    "skeleton": {"supine-to-crouch": (SupineToCrouch, "roll-over"), "kip": (Kip, None)},
}


def controller_names(model_name: str) -> list[str]:
    """The model's repertoire: the controllers a supervisor runs unless a scenario swaps
    an alternate in (`repertoire`)."""
    if model_name not in MODEL_NAMES:
        raise unknown_name("model", model_name, MODEL_NAMES)
    return sorted(REGISTRY[model_name])


def known_names(model_name: str) -> list[str]:
    """Every controller the model has: its repertoire and its alternates."""
    return sorted([*controller_names(model_name), *ALTERNATES[model_name]])


def repertoire(model_name: str, alternates=()) -> list[str]:
    """The repertoire with each of `alternates` in place of the controller it stands in for
    (or added, where it stands in for none)."""
    names = set(controller_names(model_name))
    for name in alternates:
        if name not in ALTERNATES[model_name]:
            raise unknown_name("alternate controller", name, ALTERNATES[model_name])
        names = (names - {ALTERNATES[model_name][name][1]}) | {name}
    return sorted(names)


def _classes(model_name: str) -> dict[str, type]:
    return {**REGISTRY[model_name],
            **{n: cls for n, (cls, _) in ALTERNATES[model_name].items()}}


@functools.cache
def _make(model_name: str, name: str):
    known = _classes(model_name)
    if name not in known:
        raise UserError(f"unknown controller {name!r} for model {model_name!r}; known: "
                        f"{', '.join(sorted(known))}")
    return known[name](load_model(model_name))


def automatic_names(model_name: str, alternates=()) -> list[str]:
    """The repertoire's controllers that bid on their own (not `voluntary`: those act on
    command)."""
    return [n for n in repertoire(model_name, alternates)
            if not _classes(model_name)[n].voluntary]


def make_controller(model: str | Model, name: str):
    """The controller `name` for a model (one shared object per pair, default config)."""
    model_name = model if isinstance(model, str) else model.name
    controller_names(model_name)
    return _make(model_name, name)

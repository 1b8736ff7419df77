"""pinocchio frames by name where a link and a joint share one (Choreonoid names a joint after its link).

pinocchio gives a joint and its child body each a frame named after them, so such a name matches two
frames: `getFrameId(name)` refuses it, and `buildReducedModel` fails merging them (pinocchio issue
#2313). `frame_id` picks one by type; `unique_body_names` renames the body frames out of the way on a
copy of the model, for reducing it."""

from __future__ import annotations

import pinocchio as pin

from hmpc.errors import InputError

BODY_SUFFIX = "#body"  # appended to a body frame's name that is also a joint's, by `unique_body_names`


def frame_id(model: pin.Model, name: str, kind: pin.FrameType | None = pin.FrameType.BODY) -> int:
    """The frame `name`, of type `kind` where one is (a link's body frame rather than its joint's),
    else the one frame of that name; InputError where there is none."""
    if kind is not None and model.existFrame(name, kind):
        return model.getFrameId(name, kind)
    if not model.existFrame(name):
        raise InputError(None, f"no frame {name!r} in the pinocchio model")
    return model.getFrameId(name)


def unique_body_names(model: pin.Model, keep: str) -> pin.Model:
    """A copy of `model` whose body frames named like a joint, except `keep` (the base link), end in
    `BODY_SUFFIX`; the model itself where no name repeats. Placements and inertias are unchanged."""
    joints = set(model.names)
    clash = [i for i, f in enumerate(model.frames)
             if f.type == pin.FrameType.BODY and f.name in joints and f.name != keep]
    if not clash:
        return model
    out = pin.Model(model)
    for i in clash:
        out.frames[i].name = model.frames[i].name + BODY_SUFFIX
    return out

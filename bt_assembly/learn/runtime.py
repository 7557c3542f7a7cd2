"""Loading shipped residual policies for the skill leaves (numpy only: no torch, no sb3).

A policy file is either

* one compact ``.npz`` (:mod:`bt_assembly.learn.artefact`): a **shared** model, served to leaves
  with ``residual: shared`` and, as the same model, to ``residual: skill`` leaves; or
* a ``.yaml`` manifest of per-skill models, e.g. ``{align: align.npz, insert: insert.npz}``
  (paths relative to the manifest), served to ``residual: skill`` leaves by their key; a
  ``shared`` entry may be given too. ``none`` instead of a path makes that key's leaves run
  the nominal controller on purpose (``{align: none, insert: insert.npz}`` evaluates an
  Insert model as Insert-v0 trained it); its value in the returned mapping is ``None``.

The observation shape the artefact was built for must match the tree's history length
(``18 * history_len``); a mismatch is a :class:`~bt_assembly.errors.PolicyError`.
"""

from __future__ import annotations

import os
from typing import Any

from bt_assembly.config import Param, check_params, load_yaml
from bt_assembly.errors import PolicyError
from bt_assembly.learn.artefact import CompactPolicy
from bt_assembly.learn.residual import ACTION_MODES, Policy, make_policy

KEYS = ("shared", "align", "insert")
MANIFEST_PARAMS: tuple[Param, ...] = (
    Param("shared", "str", "", "the model of residual: shared leaves (and of residual: skill "
          "leaves without their own); a path relative to the manifest, or none"),
    Param("align", "str", "", "the model of the align skill's residual: skill leaves (a path "
          "relative to the manifest, or none: the nominal controller)"),
    Param("insert", "str", "", "the model of the insert skill's residual: skill leaves (a path "
          "relative to the manifest, or none: the nominal controller)"),
)
"""The keys of a per-skill policy manifest (:data:`KEYS`), each a model file or ``none``."""


def _load_one(path: str) -> tuple[Policy, CompactPolicy]:
    cp = CompactPolicy.load(path)
    mode = cp.meta.get("action_mode", "relative")
    if mode not in ACTION_MODES:
        raise PolicyError(f"{path}: meta.action_mode {mode!r} is not one of {ACTION_MODES}")
    return make_policy(cp.act, mode), cp


def policies_from_file(path: str | os.PathLike[str],
                       history_len: int = 4) -> dict[str, Any]:
    """``{key: policy}`` for the skill leaves from an ``.npz`` or a ``.yaml`` manifest."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise PolicyError(f"{path}: policy file not found (train one with `bt-assembly "
                          "train`, or pass --policy none for the nominal controller)")
    want = (18 * history_len,)
    out: dict[str, Any] = {}
    if path.endswith((".yaml", ".yml")):
        spec = check_params(load_yaml(path), MANIFEST_PARAMS, where="", file=path)
        base = os.path.dirname(path)
        for key, rel in spec.items():
            if rel.strip().lower() == "none":
                out[key] = None
            elif rel:
                pol, cp = _load_one(os.path.join(base, rel))
                _check_shape(cp, want)
                out[key] = pol
        if not out:
            raise PolicyError(f"{path}: the manifest names no model (keys: {', '.join(KEYS)})")
        return out
    pol, cp = _load_one(path)
    _check_shape(cp, want)
    return {key: pol for key in KEYS}


def _check_shape(cp: CompactPolicy, want: tuple[int, ...]) -> None:
    if tuple(cp.obs_shape) != want:
        raise PolicyError(f"policy {cp.name} was built for observation shape "
                          f"{tuple(cp.obs_shape)}, but the skills provide {want} "
                          f"(18 x history length)")

"""A checkpoint written before a scene key existed restarts when the key holds its default (the physics
that run had), and is refused when the restarted scene sets the key otherwise. Checked on the scene dict of
a real checkpoint's meta.json, with the keys this version added removed from it."""

from __future__ import annotations

import copy
from types import SimpleNamespace

from fesed.runs.restart import check_restart
from fesed.scene.tables import load_scene

# keys that fesed gained after earlier checkpoints were written (issue 19): contact law, coupling
# coefficients, registered grain forces
NEW_KEYS = (("contact", "law"), ("contact", "poisson_ratio"), ("coupling", "lift_coefficient"),
            ("coupling", "grain_forces"))


def _restart(scene_dict, kind):
    meta = {"scene": scene_dict, "time": 0.0, "kind": kind, "mpi_ranks": 1}
    return SimpleNamespace(meta=meta, path="ckpt", run_dir="run")


def _older(scene):
    raw = copy.deepcopy(scene.to_dict())
    for table, key in NEW_KEYS:
        assert key in raw[table], f"{table}.{key}: not a key of this version"
        del raw[table][key]
    return raw


def test_a_checkpoint_without_the_new_keys_restarts_at_their_defaults():
    scene = load_scene("settling-grain")
    assert check_restart(_restart(_older(scene), scene.kind), scene) == []


def test_a_new_key_set_otherwise_than_its_default_is_refused():
    scene = load_scene("settling-grain", ["coupling.lift_coefficient=2.0"])
    errs = check_restart(_restart(_older(load_scene("settling-grain")), scene.kind), scene)
    assert len(errs) == 1 and errs[0].startswith("coupling.lift_coefficient = 2 differs")


def test_a_changed_old_key_is_still_refused():
    scene = load_scene("settling-grain", ["contact.friction=0.3"])
    errs = check_restart(_restart(_older(load_scene("settling-grain")), scene.kind), scene)
    assert any(e.startswith("contact.friction = 0.3 differs") for e in errs)

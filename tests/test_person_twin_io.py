"""The person twin on disk: full frames round trip, bad frame files, the cached twin."""

from __future__ import annotations

import json

import numpy as np
import pytest

from perceptlab.person import formats as nicr
from perceptlab.person import generate
from perceptlab.person.scenes import KINECT2
from perceptlab.person.twin import TwinFrame

SMALL = generate.TwinConfig(
    n_identities=3,
    n_orientation_only=3,
    n_shared=1,
    per_posture=1,
    per_orientation_person=1,
    per_building=1,
    min_distance=5.0,
    n_frames=0,
)


def _frame(value=2.5):
    depth = np.full((KINECT2.height, KINECT2.width), value, np.float32)
    inst = np.zeros(depth.shape, np.int32)
    inst[100:200, 50:90] = 20
    persons = [
        {
            "instance_id": 20,
            "identity": "p1",
            "posture": "sitting",
            "orientation_deg": 30.0,
            "distance": 2.5,
        }
    ]
    return TwinFrame(depth, inst, persons, np.eye(4))


def test_frame_round_trip(tmp_path):
    generate.write_frame(tmp_path, "f-0000", _frame())
    (fr,) = generate.load_frames(tmp_path)
    assert np.allclose(fr.depth, 2.5) and (fr.instance == 20).sum() == 4000
    assert fr.persons[0]["posture"] == "sitting" and np.array_equal(fr.T_cw, np.eye(4))
    assert generate.load_frames(tmp_path / "none") == []


def test_bad_frame_files_name_the_file(tmp_path):
    generate.write_frame(tmp_path, "f-0000", _frame())
    jp = tmp_path / "f-0000.json"
    good = jp.read_text()
    jp.write_text('{\n  "persons": [],\n  "T_cw": [1, 2,,]\n}')
    with pytest.raises(nicr.DatasetFormatError, match=r"f-0000.json:3"):
        generate.load_frames(tmp_path)
    jp.write_text(json.dumps({"persons": []}))
    with pytest.raises(nicr.DatasetFormatError, match=r"f-0000.json: bad frame json"):
        generate.load_frames(tmp_path)
    jp.write_text(good)
    import cv2

    cv2.imwrite(str(tmp_path / "f-0000_Depth.png"), np.zeros((10, 10), np.uint16))
    with pytest.raises(nicr.DatasetFormatError, match=r"f-0000.json: frame images must be"):
        generate.load_frames(tmp_path)
    (tmp_path / "f-0000_Instances.png").unlink()
    with pytest.raises(nicr.DatasetFormatError, match=r"f-0000_Instances.png: depth file is"):
        generate.load_frames(tmp_path)


def test_ensure_twin_caches_by_config_and_keeps_the_old_twin_on_failure(tmp_path, monkeypatch):
    d = tmp_path / "person"
    assert generate.ensure_twin(d, SMALL, progress=False)
    assert not generate.ensure_twin(d, SMALL, progress=False)  # cached
    recs = {s: nicr.load_all(d, s) for s in ("train", "valid", "test")}
    assert all(recs.values())
    ids = [{r.person_id for r in recs[s] if r.is_person} for s in recs]
    assert not (ids[0] & ids[1]) and not (ids[0] & ids[2]) and not (ids[1] & ids[2])

    def boom(*a, **k):
        raise RuntimeError("interrupted")

    monkeypatch.setattr(generate, "write_twin", boom)
    with pytest.raises(RuntimeError, match="interrupted"):
        generate.ensure_twin(
            d, generate.TwinConfig(**{**SMALL.__dict__, "seed": 1}), progress=False
        )
    # the complete old twin is still there, stamped with its own config
    assert json.loads((d / "twin_config.json").read_text())["seed"] == 0
    assert len(nicr.load_all(d, "train")) == len(recs["train"])
    assert [p.name for p in tmp_path.iterdir()] == ["person"]  # no half-written folder left

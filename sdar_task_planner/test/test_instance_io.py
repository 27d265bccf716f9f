import json

import pytest
from sdar_task_planner.feasibility import InfeasibleError
from sdar_task_planner.instance_io import (
    instance_from_dict,
    instance_to_dict,
    load_instance,
    save_instance,
    validate_instance,
)


def _doc(**override):
    obj = {
        "id": 0,
        "shape": "box",
        "size": [0.04, 0.04, 0.05],
        "start": [0.0, 0.0, 0.0],
        "goal": [0.1, 0.0, 0.0],
    }
    obj.update(override)
    return {"format": "sdar-instance/1", "name": "t", "objects": [obj]}


@pytest.mark.parametrize("suffix", [".yaml", ".json"])
def test_round_trip(tmp_path, running_example, suffix):
    path = tmp_path / f"inst{suffix}"
    save_instance(running_example, path)
    again = load_instance(path)
    assert instance_to_dict(again) == instance_to_dict(running_example)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ({"shape": "sphere"}, "object 0: field 'shape'"),
        ({"size": [0.04, 0.04]}, "object 0 field 'size'"),
        ({"start": [0.0, float("nan"), 0.0]}, "non-finite"),
        ({"id": -1}, "field 'id'"),
        ({"goal": None}, "object 0 field 'goal'"),
    ],
)
def test_malformed_fields_are_named(override, message):
    with pytest.raises(ValueError, match=message):
        instance_from_dict(_doc(**override))


def test_missing_and_duplicate(tmp_path):
    doc = _doc()
    del doc["objects"][0]["goal"]
    with pytest.raises(ValueError, match="missing field 'goal'"):
        instance_from_dict(doc)
    doc = _doc()
    doc["objects"].append(dict(doc["objects"][0]))
    with pytest.raises(ValueError, match="duplicate object id 0"):
        instance_from_dict(doc)
    with pytest.raises(ValueError, match="format"):
        instance_from_dict({"format": "other", "objects": []})
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_instance(bad)


def test_infeasible_arrangements_name_ids_and_reasons(limits):
    doc = _doc()
    doc["objects"].append(
        {
            "id": 3,
            "shape": "cylinder",
            "size": [0.04, 0.04, 0.05],
            "start": [0.02, 0.0, 0.0],
            "goal": [-0.1, 0.0, 0.0],
        }
    )
    with pytest.raises(InfeasibleError, match="start: objects 0 and 3 overlap"):
        validate_instance(instance_from_dict(doc), limits)
    doc = _doc(goal=[0.0, 0.27, 0.0])
    with pytest.raises(
        InfeasibleError, match=r"goal: object 0 lies outside the workspace by 2\.0 cm"
    ):
        validate_instance(instance_from_dict(doc), limits)
    doc = _doc(size=[0.09, 0.09, 0.05])
    with pytest.raises(InfeasibleError, match="object 0 is wider than the gripper opens"):
        validate_instance(instance_from_dict(doc), limits)
    json.dumps(instance_to_dict(instance_from_dict(_doc())))

"""RoboMP2 codebase JSON translated into this API's programs (fixture: tests/ramp/data/robomp2_codebase.json)."""

from __future__ import annotations

from pathlib import Path

from ramp_lite.codebase import load_codebase
from ramp_lite.grammar import default_grammar
from ramp_lite.robomp2 import import_codebase
from ramp_lite.sandbox import check_program, run_program

ROBOMP2 = Path(__file__).parent / "data" / "robomp2_codebase.json"


def test_known_calls_are_translated():
    imported = import_codebase(ROBOMP2)
    programs = {p["id"]: p for p in imported.programs}
    put = programs["robomp2_00_put_the_object1_into_the_object2"]
    assert put["templates"] == ["Put the {object1} into the {object2}"]
    assert put["code"] == ('obj_loc = locate("the ${object1}")\ncontainer_loc = locate("the ${object2}")\n'
                           "pick_place(obj_loc, container_loc)\n")
    turn = programs["robomp2_01_rotate_the_dragged_obj_angle_degrees"]
    assert turn["templates"] == ["Rotate the {dragged_obj} {angle} degrees"] and turn["slots"] == {"angle": "number"}
    assert turn["code"].endswith("rotate(loc, ${angle})\n")  # a turn in place, not an absolute yaw
    neighbor = programs["robomp2_02_first_put_object1_into_object2_then"]
    assert 'locate("the object to the ${direction} of the ${object1}")' in neighbor["code"]
    assert neighbor["code"].endswith("pick_place(first_loc, base_loc)\npick_place(neighbor_loc, base_loc)\n")


def test_translated_programs_fill_and_run(api):
    codebase = load_codebase(ROBOMP2)
    assert len(codebase) == 3 and len(codebase.unsupported) == 3
    program = codebase[1]
    values = program.fill("rotate the striped star 45 degrees", default_grammar())
    code = program.instantiate(values)
    check_program(code)
    run_program(code, api)
    assert api.calls == [("locate", "the striped star"), ("rotate", api.calls[1][1], 45)]
    for p in codebase:
        check_program(p.example_code)

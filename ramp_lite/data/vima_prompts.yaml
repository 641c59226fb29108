# VIMA-Bench's wording of the suite's tasks (used to measure retrieval, ramp_lite/instruction_sets.py).
#
# Each task's `prompt_template` in VIMA-Bench (vimalabs/VIMABench,
# vima_bench/tasks/task_suite/**/*.py), written with this suite's slot names: dragged_obj -> obj,
# base_obj -> container (base for same_shape and same_texture, ref for same_color), base_obj_1 /
# base_obj_2 -> first / second, angle_in_degree -> angle. VIMA-Bench fills its placeholders with
# images or with names without an article ("Put red block into green bowl then blue bowl."); here
# they are filled with an episode's own slot values. Most of the suite's plain templates are these
# wordings already (a wording the same as one of the suite's is counted once). VIMA-Bench has no
# same-color task: same_color uses its same-texture wording with "color", whose reference is the
# container itself ("... into it"), another goal than the suite's episode; it measures which
# demonstration is retrieved, not task success.
visual_manipulation:
  - "Put the {obj} into the {container}."
rotate:
  - "Rotate the {obj} {angle} degrees."
same_shape:
  - "Put all objects with the same profile as {base} into it."
same_texture:
  - "Put all objects with the same texture as {base} into it."
same_color:
  - "Put all objects with the same color as {ref} into it."
manipulate_old_neighbor:
  - "First put {obj} into {container} then put the object that was previously at its {direction} into the same {container}."
pick_in_order_then_restore:
  - "Put {obj} into {first} then {second}. Finally restore it into its original container."

# VIMA-Bench's wording of the suite's tasks (used to measure retrieval, ramp_lite/instruction_sets.py).
#
# Each task's `prompt_template` in VIMA-Bench (vimalabs/VIMABench,
# vima_bench/tasks/task_suite/**/*.py), written with this suite's slot names: dragged_obj -> obj,
# base_obj -> container (or ref where the base object is the reference), base_obj_1 / base_obj_2
# -> first / second, angle_in_degree -> angle. VIMA-Bench fills its placeholders with images or
# with names without an article ("Put red block into green bowl then blue bowl."); here they are
# filled with an episode's own slot values. VIMA-Bench has no same-color task: same_color uses
# its same-texture wording with "color". In VIMA-Bench the reference of the same-* tasks is the
# container itself ("... into it"), so those instructions name another goal than the suite's
# episode; they measure which demonstration is retrieved, not task success.
visual_manipulation:
  - "Put the {obj} into the {container}."
rotate:
  - "Rotate the {obj} {angle} degrees."
same_shape:
  - "Put all objects with the same profile as {ref} into it."
same_texture:
  - "Put all objects with the same texture as {ref} into it."
same_color:
  - "Put all objects with the same color as {ref} into it."
manipulate_old_neighbor:
  - "First put {obj} into {container} then put the object that was previously at its {direction} into the same {container}."
pick_in_order_then_restore:
  - "Put {obj} into {first} then {second}. Finally restore it into its original container."

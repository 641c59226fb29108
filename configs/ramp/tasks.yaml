# The ramp_lite task suite (loaded by ramp_lite/tasks.py: load_suite).
#
# Per task: description, generator (a scene generator of ramp_lite/tasks.py),
# templates (the plain instruction with {slot} fields, and `enriched` paraphrases
# with the same slots, like the paper's GPT-4 enriched test set; most are polite or
# padded variants, a few per task are free rephrasings the rule rewriter does not
# cover, so the enriched set measures robustness), scene parameters
# (see SceneParams) and tolerances: `tolerance` (m beyond a container's outline that
# still counts as inside), `position_tolerance` (m a rotated object may move),
# `yaw_tolerance_deg`. `env` holds the environment settings (see EnvConfig).
# Slot values are object descriptions in the data engine's words ("red block",
# "striped star", "wooden bowl"), angles, relations, directions and facts.

env:
  render: {width: 224, height: 224, shadow_size: 1024, msaa_samples: 4, store_masks: false}
  containers: [bowl, plate]

tasks:
  visual_manipulation:
    description: Put one named object into a named container.
    generator: visual_manipulation
    templates:
      - plain: "put the {obj} into the {container}"
        enriched:
          - "Could you please put the {obj} into the {container}?"
          - "Hey robot, place the {obj} in the {container}."
          - "I need you to drop the {obj} inside the {container}, thanks."
          - "Would you mind putting the {obj} into the {container}?"
          - "Kindly move the {obj} into the {container} for me."
          - "Take the {obj} and drop it into the {container}."
    scene: {distractors: [2, 4], num_containers: [1, 2]}

  rotate:
    description: Rotate one named object in place by an angle.
    generator: rotate
    templates:
      - plain: "rotate the {obj} by {angle} degrees"
        enriched:
          - "Would you mind turning the {obj} by {angle} degrees?"
          - "Please spin the {obj} {angle} degrees."
          - "Could you rotate the {obj} by {angle} degrees for me?"
          - "I'd like you to twist the {obj} by {angle} degrees, carefully."
          - "Hey robot, turn the {obj} {angle} degrees please."
          - "Give the {obj} a {angle} degree turn."
    scene: {distractors: [2, 4]}

  same_shape:
    description: Put every object with the same shape as a reference object into a container.
    generator: same_shape
    templates:
      - plain: "put all objects with the same shape as the {ref} into the {container}"
        enriched:
          - "Please put every object that has the same shape as the {ref} into the {container}."
          - "Could you move all the objects sharing the same shape as the {ref} into the {container}?"
          - "I want you to place each object with the same form as the {ref} in the {container}."
          - "Would you please put all objects with the same shape as the {ref} inside the {container}?"
          - "Gather everything shaped like the {ref} and put it in the {container}."
    scene: {distractors: [2, 3], matches: [1, 2], objects: [block, cylinder, star, heart, hexagon, triangle, cross]}

  same_color:
    description: Put every object with the same color as a reference object into a container.
    generator: same_color
    templates:
      - plain: "put all objects with the same color as the {ref} into the {container}"
        enriched:
          - "Could you please put all the objects with the same colour as the {ref} into the {container}?"
          - "Move every object having the same color as the {ref} into the {container}, please."
          - "Kindly place all items that share the same colour as the {ref} in the {container}."
          - "I need you to put all objects with the same color as the {ref} inside the {container}."
          - "Every object sharing the color of the {ref} belongs in the {container}, please put them there."
    scene: {distractors: [2, 3], matches: [1, 2]}

  same_texture:
    description: Put every object with the same texture as a reference object into a container.
    generator: same_texture
    templates:
      - plain: "put all objects with the same texture as the {ref} into the {container}"
        enriched:
          - "Please put every object with the same texture as the {ref} into the {container}."
          - "Could you move all the objects that have the same pattern as the {ref} into the {container}?"
          - "I'd like you to place each object sharing the same texture as the {ref} in the {container}."
          - "Would you mind putting all objects with the same texture as the {ref} inside the {container}?"
          - "Collect the objects patterned like the {ref} into the {container}."
    scene: {distractors: [2, 3], matches: [1, 2], texture_prob: 0.0}

  manipulate_old_neighbor:
    description: Put an object into a container, then the object that was next to it into the same container.
    generator: manipulate_old_neighbor
    templates:
      - plain: "first put the {obj} into the {container} then put the object that was previously at its {direction} into the same {container}"
        enriched:
          - "First, please put the {obj} in the {container}, and then put the object that was previously at its {direction} into the same {container}."
          - "Could you first place the {obj} into the {container}, after that put the object that was previously at its {direction} into the same {container}?"
          - "Hey robot, first move the {obj} inside the {container} and then put the object that was previously at its {direction} into the same {container}, thanks."
    scene: {distractors: [1, 2], directions: [left, right]}

  pick_in_order_then_restore:
    description: Move an object through two containers in order, then back into the one it started in.
    generator: pick_in_order_then_restore
    templates:
      - plain: "put the {obj} into the {first} then the {second} and finally restore it into its original container"
        enriched:
          - "Please put the {obj} into the {first}, then the {second}, and lastly restore it into its original container."
          - "Could you put the {obj} in the {first} then the {second} and at the end restore it into its original container?"
          - "I'd like you to put the {obj} into the {first}, after that the {second}, and finally restore it into its original container."
    scene: {distractors: [1, 2], objects: [block, cylinder]}

  interfering_manipulation:
    description: Put an object into a container after moving away the object lying on it.
    generator: interfering_manipulation
    templates:
      - plain: "put the {obj} into the {container} but first move away the object lying on it"
        enriched:
          - "Please put the {obj} in the {container}, but first move away the object lying on it."
          - "Could you put the {obj} into the {container} but first move away the object lying on it, thanks?"
          - "Hey robot, kindly put the {obj} inside the {container}, but first move away the object lying on it."
    scene: {distractors: [1, 3], objects: [block, cylinder]}

  spatial:
    description: Put the object that stands in a spatial relation to an anchor into a container.
    generator: spatial
    templates:
      - plain: "put the {obj} {relation} the {anchor} into the {container}"
        enriched:
          - "Could you please put the {obj} {relation} the {anchor} into the {container}?"
          - "Hey robot, place the {obj} {relation} the {anchor} in the {container}."
          - "I need you to put the {obj} {relation} the {anchor} inside the {container}, thanks."
          - "Would you mind putting the {obj} {relation} the {anchor} into the {container}?"
          - "The {obj} that sits {relation} the {anchor} should go into the {container}."
    scene:
      anchors: [cup, bottle, book]
      objects: [block, cylinder, star, heart, hexagon]
      distractor_objects: [triangle, cross, diamond, pentagon]

  knowledge:
    description: Put an object picked out by common-sense knowledge into a container.
    generator: knowledge
    templates:
      - plain: "put something {fact_np} into the {container}"
        enriched:
          - "Could you please put something {fact_np} into the {container}?"
          - "Hey robot, place something {fact_np} in the {container}."
          - "I'd like you to put something {fact_np} inside the {container}, thanks."
      - plain: "put the thing that {fact_vp} into the {container}"
        enriched:
          - "Please put the thing that {fact_vp} in the {container}."
          - "Could you move the thing that {fact_vp} into the {container}?"
          - "Would you mind putting the thing that {fact_vp} inside the {container}?"
    scene:
      facts: [edible, can_cut, fixes_screws, for_writing]
      objects: [apple, banana, knife, screwdriver, pencil]
      distractor_objects: [apple, banana, knife, screwdriver, pencil, hammer, book, block, star, heart]

# The ramp_lite task suite (loaded by ramp_lite/tasks.py: load_suite): VIMA-Bench's 17 tasks
# under VIMA-Bench's names, and four tasks of our own (same_color, interfering_manipulation,
# spatial, knowledge).
#
# Per task: description, primitives (the robot API actions it needs), generator (a scene
# generator of ramp_lite/task_scenes.py; it fills the slots named there), templates (VIMA-Bench's
# prompt template first, its image placeholders filled with their text form; then plain
# phrasings; each with `enriched` paraphrases using the same slots, like the paper's GPT-4
# enriched test set; a few are free rephrasings the rule rewriter does not cover), scene
# parameters (see SceneParams) and tolerances: `tolerance` (m beyond a container's outline that
# still counts as inside), `position_tolerance` (m a rotated object may move),
# `place_tolerance` (m from where a goal scene or frame has an object), `yaw_tolerance_deg`.
# Slot values are object descriptions in the data engine's words ("red block", "striped star"),
# angles, directions, made-up words, and text forms of VIMA's pictures: "scene with the red
# heart at (80, 120) and the ..." (pixel positions in that picture, same camera), "the green
# heart turned 40 degrees".
#
# `levels` are VIMA-Bench's evaluation partitions (vima_bench/tasks/partition_files): L1 new
# placements, L2 new combinations (objects take the containers' colors and textures and the
# other way round), L3 held-out objects (never in another level's scenes, in the codebase's
# demonstrations or in perceptor training scenes), L4 tasks the planner has no demonstration of.

assets: [assets.yaml]

env:
  render: {width: 224, height: 224, shadow_size: 1024, msaa_samples: 4, store_masks: false}
  containers: [bowl, plate, square, pallet, pan]
  fixtures: [three_sided_rectangle]
  markings: [line]

levels:
  L1:
    description: placement generalization (new placements of seen objects, looks and tasks)
    tasks: &seen_tasks [visual_manipulation, scene_understanding, rotate, rearrange, rearrange_then_restore,
                        novel_adj, novel_noun, twist, follow_order, sweep_without_exceeding, same_shape,
                        manipulate_old_neighbor, pick_in_order_then_restore,
                        same_color, interfering_manipulation, spatial, knowledge]
  L2:
    description: combinatorial generalization (seen objects and looks in new combinations)
    tasks: *seen_tasks
    swap_looks: true
  L3:
    description: novel objects (objects and containers held out of demonstrations and training data)
    tasks: [visual_manipulation, scene_understanding, rotate, rearrange, rearrange_then_restore,
            novel_adj, novel_noun, twist, follow_order, same_shape, manipulate_old_neighbor,
            pick_in_order_then_restore, same_color, interfering_manipulation, spatial]
    held_out_objects: [letter_R, diamond, hexagon, star]
    held_out_containers: [pallet, pan]
  L4:
    description: novel tasks (no demonstration of the task in the codebase)
    tasks: [sweep_without_touching, novel_adj_and_noun, follow_motion, same_texture]
    without_demonstrations: true

tasks:
  visual_manipulation:
    description: Put one named object into a named container.
    generator: visual_manipulation
    templates:
      - plain: "Put the {obj} into the {container}."
        enriched:
          - "Could you please put the {obj} into the {container}?"
          - "Hey robot, place the {obj} in the {container}."
          - "I need you to drop the {obj} inside the {container}, thanks."
          - "Would you mind putting the {obj} into the {container}?"
          - "Kindly move the {obj} into the {container} for me."
          - "Take the {obj} and drop it into the {container}."
    scene:
      objects: &dragged [block, l_block, letter_A, letter_E, letter_M, letter_T, letter_V, cross, triangle, heart,
                         ring, pentagon]
      containers: &bases [bowl, plate, square]
      distractors: [1, 3]
      num_containers: [1, 2]

  scene_understanding:
    description: Put the object of one color that the scene image shows into the container of another color.
    generator: scene_understanding
    templates:
      - plain: "Put the {texture} object in {scene} into the {base_texture} object."
        enriched:
          - "Could you please put the {texture} object in {scene} into the {base_texture} object?"
          - "Hey robot, put the {texture} object in {scene} into the {base_texture} object, thanks."
          - "I'd like you to put the {texture} object in {scene} into the {base_texture} object."
    scene: {objects: *dragged, containers: *bases, distractors: [1, 2]}

  rotate:
    description: Rotate one named object in place, clockwise, by an angle.
    generator: rotate
    templates:
      - plain: "Rotate the {obj} {angle} degrees."
        enriched:
          - "Please spin the {obj} {angle} degrees."
          - "Hey robot, turn the {obj} {angle} degrees please."
          - "Could you rotate the {obj} {angle} degrees for me?"
      - plain: "rotate the {obj} by {angle} degrees"
        enriched:
          - "Would you mind turning the {obj} by {angle} degrees?"
          - "Could you rotate the {obj} by {angle} degrees for me?"
          - "I'd like you to twist the {obj} by {angle} degrees, carefully."
          - "Give the {obj} a {angle} degree turn."
    scene:
      objects: &asymmetric [letter_A, letter_E, letter_M, letter_T, letter_V, heart, l_block]
      novel_objects: [letter_R]
      distractors: [1, 2]

  rearrange:
    description: Move objects to where the goal scene image has them.
    generator: rearrange
    templates:
      - plain: "Rearrange to this {scene}."
        enriched:
          - "Please rearrange to this {scene}."
          - "Could you rearrange to this {scene}?"
          - "Hey robot, rearrange to this {scene}, thanks."
    scene: {objects: *dragged}

  rearrange_then_restore:
    description: Move objects to where the goal scene image has them, then back to where they were.
    generator: rearrange_then_restore
    templates:
      - plain: "Rearrange objects to this setup {scene} and then restore."
        enriched:
          - "Please rearrange objects to this setup {scene} and then restore."
          - "Could you rearrange objects to this setup {scene} and then restore?"
          - "Hey robot, rearrange objects to this setup {scene} and then restore, thanks."
    scene: {objects: *dragged}

  novel_adj:
    description: Learn a made-up adjective (smaller or larger) from example pairs; put the object it names into a container.
    generator: novel_adj
    templates:
      - plain: "{blicker1} is {adj} than {less_blicker1}. {blicker2} is {adj} than {less_blicker2}. {blicker3} is {adj} than {less_blicker3}. Put the {adv}{adj} {obj} into the {base}."
        enriched:
          - "{blicker1} is {adj} than {less_blicker1}. {blicker2} is {adj} than {less_blicker2}. {blicker3} is {adj} than {less_blicker3}. Could you please put the {adv}{adj} {obj} into the {base}?"
          - "{blicker1} is {adj} than {less_blicker1}. {blicker2} is {adj} than {less_blicker2}. {blicker3} is {adj} than {less_blicker3}. Hey robot, put the {adv}{adj} {obj} into the {base}, thanks."
          - "{blicker1} is {adj} than {less_blicker1}. {blicker2} is {adj} than {less_blicker2}. {blicker3} is {adj} than {less_blicker3}. I'd like you to put the {adv}{adj} {obj} into the {base}."
    scene: {objects: *dragged, containers: *bases, distractors: [0, 1]}

  novel_noun:
    description: Learn made-up names of an object and a container from their pictures; put one into the other.
    generator: novel_noun
    templates:
      - plain: "This is a {obj_noun} {obj_picture}. This is a {base_noun} {base_picture}. Put a {obj_noun} into a {base_noun}."
        enriched:
          - "This is a {obj_noun} {obj_picture}. This is a {base_noun} {base_picture}. Could you please put a {obj_noun} into a {base_noun}?"
          - "This is a {obj_noun} {obj_picture}. This is a {base_noun} {base_picture}. Hey robot, put a {obj_noun} into a {base_noun}, thanks."
          - "This is a {obj_noun} {obj_picture}. This is a {base_noun} {base_picture}. I'd like you to put a {obj_noun} into a {base_noun}."
      - plain: "This is a {base_noun} {base_picture}. This is a {obj_noun} {obj_picture}. Put a {obj_noun} into a {base_noun}."
        enriched:
          - "This is a {base_noun} {base_picture}. This is a {obj_noun} {obj_picture}. Could you please put a {obj_noun} into a {base_noun}?"
          - "This is a {base_noun} {base_picture}. This is a {obj_noun} {obj_picture}. Hey robot, put a {obj_noun} into a {base_noun}, thanks."
          - "This is a {base_noun} {base_picture}. This is a {obj_noun} {obj_picture}. I'd like you to put a {obj_noun} into a {base_noun}."
    scene: {objects: *dragged, containers: *bases, distractors: [1, 2]}

  novel_adj_and_noun:
    description: novel_adj and novel_noun at once (a made-up adjective and made-up names).
    generator: novel_adj_and_noun
    templates:
      - plain: "This is a {obj_noun} {obj_picture}. This is a {base_noun} {base_picture}. {blicker1} is {adj} than {less_blicker1}. {blicker2} is {adj} than {less_blicker2}. {blicker3} is {adj} than {less_blicker3}. Put the {adv}{adj} {obj_noun} into the {base_noun}."
        enriched:
          - "This is a {obj_noun} {obj_picture}. This is a {base_noun} {base_picture}. {blicker1} is {adj} than {less_blicker1}. {blicker2} is {adj} than {less_blicker2}. {blicker3} is {adj} than {less_blicker3}. Could you please put the {adv}{adj} {obj_noun} into the {base_noun}?"
          - "This is a {obj_noun} {obj_picture}. This is a {base_noun} {base_picture}. {blicker1} is {adj} than {less_blicker1}. {blicker2} is {adj} than {less_blicker2}. {blicker3} is {adj} than {less_blicker3}. Hey robot, put the {adv}{adj} {obj_noun} into the {base_noun}, thanks."
          - "This is a {obj_noun} {obj_picture}. This is a {base_noun} {base_picture}. {blicker1} is {adj} than {less_blicker1}. {blicker2} is {adj} than {less_blicker2}. {blicker3} is {adj} than {less_blicker3}. I'd like you to put the {adv}{adj} {obj_noun} into the {base_noun}."
      - plain: "This is a {base_noun} {base_picture}. This is a {obj_noun} {obj_picture}. {blicker1} is {adj} than {less_blicker1}. {blicker2} is {adj} than {less_blicker2}. {blicker3} is {adj} than {less_blicker3}. Put the {adv}{adj} {obj_noun} into the {base_noun}."
        enriched:
          - "This is a {base_noun} {base_picture}. This is a {obj_noun} {obj_picture}. {blicker1} is {adj} than {less_blicker1}. {blicker2} is {adj} than {less_blicker2}. {blicker3} is {adj} than {less_blicker3}. Could you please put the {adv}{adj} {obj_noun} into the {base_noun}?"
          - "This is a {base_noun} {base_picture}. This is a {obj_noun} {obj_picture}. {blicker1} is {adj} than {less_blicker1}. {blicker2} is {adj} than {less_blicker2}. {blicker3} is {adj} than {less_blicker3}. Hey robot, put the {adv}{adj} {obj_noun} into the {base_noun}, thanks."
          - "This is a {base_noun} {base_picture}. This is a {obj_noun} {obj_picture}. {blicker1} is {adj} than {less_blicker1}. {blicker2} is {adj} than {less_blicker2}. {blicker3} is {adj} than {less_blicker3}. I'd like you to put the {adv}{adj} {obj_noun} into the {base_noun}."
    scene: {objects: *dragged, containers: *bases}

  twist:
    description: Learn what 'twist' means (a turn by one angle) from before/after pictures; twist every object of one color.
    generator: twist
    primitives: [rotate]
    templates:
      - plain: "\"Twist\" is defined as rotating object a specific angle. For examples: From {before1} to {after1}. From {before2} to {after2}. From {before3} to {after3}. Now twist all {texture} objects."
        enriched:
          - "\"Twist\" is defined as rotating object a specific angle. For examples: From {before1} to {after1}. From {before2} to {after2}. From {before3} to {after3}. Could you please now twist all {texture} objects?"
          - "\"Twist\" is defined as rotating object a specific angle. For examples: From {before1} to {after1}. From {before2} to {after2}. From {before3} to {after3}. Hey robot, now twist all {texture} objects, thanks."
          - "\"Twist\" is defined as rotating object a specific angle. For examples: From {before1} to {after1}. From {before2} to {after2}. From {before3} to {after3}. I'd like you to now twist all {texture} objects."
    scene:
      objects: *asymmetric
      novel_objects: [letter_R]
      angles: [30, 60, 90, 120, 150, 180, 210, 240, 270, 300, 330]

  follow_motion:
    description: Move an object through the places the frames show, in order.
    generator: follow_motion
    templates:
      - plain: "Follow this motion for {obj}: {frame1} {frame2} {frame3}."
        enriched:
          - "Please follow this motion for {obj}: {frame1} {frame2} {frame3}."
          - "Could you follow this motion for {obj}: {frame1} {frame2} {frame3}?"
          - "Hey robot, follow this motion for {obj}: {frame1} {frame2} {frame3}, thanks."
    scene: {objects: *dragged}

  follow_order:
    description: Stack objects the way the frames show, move by move.
    generator: follow_order
    templates:
      - plain: "Stack objects in this order {frame1} {frame2} {frame3}."
        enriched:
          - "Please stack objects in this order {frame1} {frame2} {frame3}."
          - "Could you stack objects in this order {frame1} {frame2} {frame3}?"
          - "Hey robot, stack objects in this order {frame1} {frame2} {frame3}, thanks."
    scene:
      objects: [l_block, letter_A, letter_E, letter_M, letter_T, letter_V, cross, triangle, heart, pentagon]
      novel_objects: [letter_R, diamond, hexagon, star]

  sweep_without_exceeding:
    description: Sweep some blocks into the three-sided rectangle with the spatula, never reaching the line inside it.
    generator: sweep_without_exceeding
    primitives: [sweep]
    templates:
      - plain: "Sweep {quantity} {swept} into {bounds} without exceeding {constraint}."
        enriched:
          - "Please sweep {quantity} {swept} into {bounds} without exceeding {constraint}."
          - "Could you sweep {quantity} {swept} into {bounds} without exceeding {constraint}?"
          - "Hey robot, sweep {quantity} {swept} into {bounds} without exceeding {constraint}, thanks."
    scene: {objects: [block]}

  sweep_without_touching:
    description: Sweep some blocks into the three-sided rectangle with the spatula, around the line in front of it.
    generator: sweep_without_touching
    primitives: [sweep]
    templates:
      - plain: "Sweep {quantity} {swept} into {bounds} without touching {constraint}."
        enriched:
          - "Please sweep {quantity} {swept} into {bounds} without touching {constraint}."
          - "Could you sweep {quantity} {swept} into {bounds} without touching {constraint}?"
          - "Hey robot, sweep {quantity} {swept} into {bounds} without touching {constraint}, thanks."
    scene: {objects: [block]}

  same_texture:
    description: Put every object with the texture of a textured container into that container.
    generator: same_texture
    templates:
      - plain: "Put all objects with the same texture as {base} into it."
        enriched:
          - "Could you please put all objects with the same texture as {base} into it?"
          - "Hey robot, put all objects with the same texture as {base} into it, thanks."
          - "I'd like you to put all objects with the same texture as {base} into it."
      - plain: "Put all objects with the same texture as the {base} into it."
        enriched:
          - "Please put every object with the same texture as the {base} into it."
          - "Could you move all the objects that have the same pattern as the {base} into it?"
          - "Would you mind putting all objects with the same texture as the {base} into it?"
    scene: {objects: *dragged, containers: [bowl, square], distractors: [1, 1]}

  same_shape:
    description: Put every object whose outline (square or round) matches a container's into that container.
    generator: same_shape
    templates:
      - plain: "Put all objects with the same profile as {base} into it."
        enriched:
          - "Could you please put all objects with the same profile as {base} into it?"
          - "Hey robot, put all objects with the same profile as {base} into it, thanks."
          - "I'd like you to put all objects with the same profile as {base} into it."
      - plain: "Put all objects with the same profile as the {base} into it."
        enriched:
          - "Please put every object with the same profile as the {base} into it."
          - "Would you please put all objects with the same profile as the {base} into it?"
          - "Gather everything with the same profile as the {base} and put it into it."
    scene:
      objects: *dragged
      containers: *bases
      novel_objects: [block, letter_R, diamond, hexagon, star]
      distractors: [1, 1]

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
    scene: {objects: *dragged, containers: *bases, distractors: [2, 3], matches: [1, 2]}

  manipulate_old_neighbor:
    description: Put an object into a container, then the object that was next to it into the same container.
    generator: manipulate_old_neighbor
    templates:
      - plain: "First put {obj} into {container} then put the object that was previously at its {direction} into the same {container}."
        enriched:
          - "First, please put {obj} into {container}, then put the object that was previously at its {direction} into the same {container}."
          - "Could you first put {obj} into {container} then put the object that was previously at its {direction} into the same {container}?"
          - "Hey robot, first put {obj} into {container} then put the object that was previously at its {direction} into the same {container}, thanks."
      - plain: "first put the {obj} into the {container} then put the object that was previously at its {direction} into the same {container}"
        enriched:
          - "First, please put the {obj} in the {container}, and then put the object that was previously at its {direction} into the same {container}."
          - "Could you first place the {obj} into the {container}, after that put the object that was previously at its {direction} into the same {container}?"
          - "Hey robot, first move the {obj} inside the {container} and then put the object that was previously at its {direction} into the same {container}, thanks."
    scene: {objects: *dragged, containers: *bases, distractors: [1, 2]}

  pick_in_order_then_restore:
    description: Move an object through two containers in order, then back into the one it started in.
    generator: pick_in_order_then_restore
    templates:
      - plain: "Put {obj} into {first} then {second}. Finally restore it into its original container."
        enriched:
          - "Please put {obj} into {first} then {second}. Finally restore it into its original container."
          - "Could you put {obj} into {first} then {second}? Finally restore it into its original container."
          - "Hey robot, put {obj} into {first} then {second}. Finally restore it into its original container, thanks."
      - plain: "put the {obj} into the {first} then the {second} and finally restore it into its original container"
        enriched:
          - "Please put the {obj} into the {first}, then the {second}, and lastly restore it into its original container."
          - "Could you put the {obj} in the {first} then the {second} and at the end restore it into its original container?"
          - "I'd like you to put the {obj} into the {first}, after that the {second}, and finally restore it into its original container."
    scene:
      objects: [block, cross, triangle, heart, pentagon]
      novel_objects: [diamond, hexagon, star]
      containers: [bowl, square]
      novel_containers: [pallet]
      distractors: [1, 2]

  interfering_manipulation:
    description: Put an object into a container after moving away the object lying on it.
    generator: interfering_manipulation
    templates:
      - plain: "put the {obj} into the {container} but first move away the object lying on it"
        enriched:
          - "Please put the {obj} in the {container}, but first move away the object lying on it."
          - "Could you put the {obj} into the {container} but first move away the object lying on it, thanks?"
          - "Hey robot, kindly put the {obj} inside the {container}, but first move away the object lying on it."
    scene:
      objects: [block, cylinder]
      novel_objects: [hexagon, star]
      distractors: [1, 3]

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
      objects: [block, cylinder, heart, cross, letter_T]
      distractor_objects: [triangle, pentagon, ring, l_block]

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
      distractor_objects: [apple, banana, knife, screwdriver, pencil, hammer, book, block, heart]

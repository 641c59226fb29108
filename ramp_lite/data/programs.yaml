# Demonstration programs of the RAMP codebase (see ramp_lite/codebase.py).
#
# Each program: id, task (a task of the suite, or a distractor's domain with
# distractor: true), templates (instruction phrasings with {slot} fields; the first
# is canonical), slots (the kind of each slot, see ramp_lite/grammar.py: object (the
# default), objects, number, relation, direction, attribute, fact_np, fact_vp, text),
# example (slot values used to show the demonstration; default: the first fill),
# annotation (one line on what the program does) and code, where ${slot} marks where a
# slot's value goes (object values come without their article: the code says "the ${obj}").
#
# fills: slot values of each kind that every suite demonstration is indexed with (its
# templates filled with the i-th value of each pool, the k-th slot of a kind taking the
# (i + k)-th value), instead of its own example. All demonstrations share these words, so
# retrieval goes by the wording of the instruction, not by an object name one example
# happens to use. Distractors are indexed with their own example.

fills:
  object: [red block, green bowl, striped star, white plate]
  objects: [red block and green bowl, green bowl and striped star, "striped star, white plate and red block", white plate and red block]
  number: ["90", "45", "150", "30"]
  relation: [left of, right of, in front of, behind]
  direction: [left, right]
  attribute: [color, shape, texture, pattern]
  fact_np: [edible, to cut with, to write with, i can eat]
  fact_vp: [can be eaten, tightens screws, is used for writing, can cut things]

programs:
  # ---------------------------------------------------------------- task suite
  - id: visual_manipulation_box
    task: visual_manipulation
    templates:
      - "put the {obj} into the {container}"
      - "put the {obj} in the {container}"
    example: {obj: red block, container: green bowl}
    annotation: Pick up one named object and put it into a named container.
    code: |
      obj = detect("the ${obj}")[0]
      container = detect("the ${container}")[0]
      pick_place(obj, container)

  - id: visual_manipulation_point
    task: visual_manipulation
    templates:
      - "place the {obj} into the {container}"
      - "drop the {obj} into the {container}"
      - "take the {obj} and put it into the {container}"
    example: {obj: blue heart, container: yellow pan}
    annotation: Locate an object and a container by name and drop the object into the container.
    code: |
      obj = locate("the ${obj}")
      container = locate("the ${container}")
      pick_place(obj, container)

  - id: visual_manipulation_many
    task: visual_manipulation
    templates:
      - "put the {objs} into the {container}"
      - "put the {objs} in the {container}"
    slots: {objs: objects}
    example: {objs: red block and green star, container: white bowl}
    annotation: Put each of several named objects into one named container.
    code: |
      container = detect("the ${container}")[0]
      for name in ${objs}:
          pick_place(detect("the " + name)[0], container)

  - id: rotate_by_degrees
    task: rotate
    templates:
      - "rotate the {obj} by {angle} degrees"
      - "rotate the {obj} {angle} degrees"
    slots: {angle: number}
    example: {obj: orange star, angle: "120"}
    annotation: Rotate one named object in place by a given angle in degrees.
    code: |
      obj = detect("the ${obj}")[0]
      rotate(obj, ${angle})

  - id: rotate_turn
    task: rotate
    templates:
      - "turn the {obj} by {angle} degrees"
      - "spin the {obj} {angle} degrees"
      - "give the {obj} a {angle} degree turn"
    slots: {angle: number}
    example: {obj: purple letter m, angle: "45"}
    annotation: Turn an object around its vertical axis by an angle in degrees.
    code: |
      obj = locate("the ${obj}")
      rotate(obj, ${angle})

  - id: same_shape_all
    task: same_shape
    templates:
      - "put all objects with the same shape as the {ref} into the {container}"
      - "put all the objects with the same shape as the {ref} into the {container}"
    example: {ref: red block, container: wooden bowl}
    annotation: Find every object that has the same shape as a reference object and put each into a container.
    code: |
      container = detect("the ${container}")[0]
      for obj in detect_same("shape", "the ${ref}"):
          pick_place(obj, container)

  - id: same_shape_profile
    task: same_shape
    templates:
      - "put all objects with the same profile as the {ref} into the {container}"
      - "put every object shaped like the {ref} into the {container}"
      - "gather everything shaped like the {ref} and put it into the {container}"
    example: {ref: green hexagon, container: blue pan}
    annotation: Move all objects whose profile matches the reference object into the container.
    code: |
      container = locate("the ${container}")
      same = detect_same("shape", "the ${ref}")
      for obj in same:
          pick_place(obj, container)

  - id: same_color_all
    task: same_color
    templates:
      - "put all objects with the same color as the {ref} into the {container}"
      - "put all the objects with the same colour as the {ref} into the {container}"
    example: {ref: yellow cylinder, container: white bowl}
    annotation: Find every object that has the same color as a reference object and put each into a container.
    code: |
      container = detect("the ${container}")[0]
      for obj in detect_same("color", "the ${ref}"):
          pick_place(obj, container)

  - id: same_color_match
    task: same_color
    templates:
      - "put every object colored like the {ref} into the {container}"
      - "put the objects matching the color of the {ref} into the {container}"
      - "every object sharing the color of the {ref} belongs in the {container}"
    example: {ref: blue star, container: red plate}
    annotation: Move all objects whose color matches the reference object into the container.
    code: |
      container = locate("the ${container}")
      for obj in detect_same("color", "the ${ref}"):
          pick_place(obj, container)

  - id: same_texture_all
    task: same_texture
    templates:
      - "put all objects with the same texture as the {ref} into the {container}"
      - "put all the objects with the same texture as the {ref} into the {container}"
    example: {ref: striped block, container: green bowl}
    annotation: Find every object that has the same texture as a reference object and put each into a container.
    code: |
      container = detect("the ${container}")[0]
      for obj in detect_same("texture", "the ${ref}"):
          pick_place(obj, container)

  - id: same_texture_pattern
    task: same_texture
    templates:
      - "put every object with the same pattern as the {ref} into the {container}"
      - "put the objects whose texture matches the {ref} into the {container}"
      - "collect the objects patterned like the {ref} into the {container}"
    example: {ref: polka-dot heart, container: wooden pan}
    annotation: Move all objects whose surface pattern matches the reference object into the container.
    code: |
      container = locate("the ${container}")
      for obj in detect_same("texture", "the ${ref}"):
          pick_place(obj, container)

  - id: same_shape_into_it
    task: same_shape
    templates:
      - "put all objects with the same profile as the {ref} into it"
      - "put all objects with the same shape as the {ref} into it"
    example: {ref: green pan}
    annotation: Put every object with the same shape as the reference object into that reference object.
    code: |
      base = detect("the ${ref}")[0]
      for obj in detect_same("shape", "the ${ref}"):
          pick_place(obj, base)

  - id: same_color_into_it
    task: same_color
    templates:
      - "put all objects with the same color as the {ref} into it"
    example: {ref: yellow bowl}
    annotation: Put every object with the same color as the reference object into that reference object.
    code: |
      base = detect("the ${ref}")[0]
      for obj in detect_same("color", "the ${ref}"):
          pick_place(obj, base)

  - id: same_texture_into_it
    task: same_texture
    templates:
      - "put all objects with the same texture as the {ref} into it"
    example: {ref: wooden bowl}
    annotation: Put every object with the same texture as the reference object into that reference object.
    code: |
      base = detect("the ${ref}")[0]
      for obj in detect_same("texture", "the ${ref}"):
          pick_place(obj, base)

  - id: manipulate_old_neighbor
    task: manipulate_old_neighbor
    templates:
      - "first put the {obj} into the {container} then put the object that was previously at its {direction} into the same {container}"
      - "first put the {obj} into the {container}, then put the object that was previously at its {direction} into the same {container}"
    slots: {direction: direction}
    example: {obj: red block, container: green bowl, direction: left}
    annotation: Remember the neighbour of an object before moving it, put the object into a container, then put the old neighbour into the same container.
    code: |
      neighbor = detect("the object to the ${direction} of the ${obj}")[0]
      container = detect("the ${container}")[0]
      pick_place(detect("the ${obj}")[0], container)
      pick_place(neighbor, container)

  - id: manipulate_old_neighbor_next
    task: manipulate_old_neighbor
    templates:
      - "put the {obj} into the {container} and then put its old {direction} neighbor into the same {container}"
      - "put the {obj} into the {container}, then move the object previously at its {direction} into the same {container}"
      - "first put the {obj} into the {container}, then put the object previously at its {direction} into the same {container}"
    slots: {direction: direction}
    example: {obj: blue cylinder, container: red pan, direction: right}
    annotation: Move an object into a container and afterwards move the object that used to be beside it into the same container.
    code: |
      neighbor = locate("the object to the ${direction} of the ${obj}")
      container = locate("the ${container}")
      pick_place(locate("the ${obj}"), container)
      pick_place(neighbor, container)

  - id: pick_in_order_then_restore
    task: pick_in_order_then_restore
    templates:
      - "put the {obj} into the {first} then the {second} and finally restore it into its original container"
      - "put the {obj} into the {first}, then the {second}, finally restore it into its original container"
      - "put the {obj} into the {first}, then into the {second}, finally restore it into its original container"
    example: {obj: yellow heart, first: red bowl, second: blue bowl}
    annotation: Move one object through two containers in order, then put it back where it started.
    code: |
      start = detect("the ${obj}")[0].center
      pick_place(detect("the ${obj}")[0], detect("the ${first}")[0])
      pick_place(detect("the ${obj}")[0], detect("the ${second}")[0])
      pick_place(detect("the ${obj}")[0], start)

  - id: pick_in_order_then_restore_sequence
    task: pick_in_order_then_restore
    templates:
      - "move the {obj} to the {first} and then to the {second} and then back to where it was"
      - "move the {obj} into the {first}, then into the {second}, then restore it to its initial position"
    example: {obj: green star, first: wooden pan, second: white bowl}
    annotation: Visit two containers in sequence with one object and restore it to its initial place.
    code: |
      start = locate("the ${obj}")
      for name in ["${first}", "${second}"]:
          pick_place(locate("the ${obj}"), locate("the " + name))
      pick_place(locate("the ${obj}"), start)

  - id: interfering_manipulation
    task: interfering_manipulation
    templates:
      - "put the {obj} into the {container} but first move away the object lying on it"
      - "put the {obj} into the {container}, but first move away the object lying on it"
    example: {obj: red block, container: green bowl}
    annotation: Clear any object lying on top of the target by setting it aside, then put the target into the container.
    code: |
      for blocker in detect("the object on top of the ${obj}"):
          pick_place(blocker, free_spot())
      pick_place(detect("the ${obj}")[0], detect("the ${container}")[0])

  - id: interfering_manipulation_clear
    task: interfering_manipulation
    templates:
      - "something is lying on the {obj}, remove it and then put the {obj} into the {container}"
      - "clear the object on top of the {obj} and then put the {obj} into the {container}"
    example: {obj: blue cylinder, container: wooden pan}
    annotation: Remove the interfering object stacked on the target first, then move the target into the container.
    code: |
      blockers = detect("the object on top of the ${obj}")
      for blocker in blockers:
          pick_place(blocker, free_spot())
      pick_place(locate("the ${obj}"), locate("the ${container}"))

  - id: spatial_relation
    task: spatial
    templates:
      - "put the {obj} {relation} the {anchor} into the {container}"
      - "put the {obj} that is {relation} the {anchor} into the {container}"
    slots: {relation: relation}
    example: {obj: block, relation: left of, anchor: cup, container: bowl}
    annotation: Find the object standing in a spatial relation to an anchor object and put it into a container.
    code: |
      obj = detect("the ${obj} ${relation} the ${anchor}")[0]
      container = detect("the ${container}")[0]
      pick_place(obj, container)

  - id: spatial_relation_locate
    task: spatial
    templates:
      - "place the {obj} {relation} the {anchor} into the {container}"
      - "pick the {obj} located {relation} the {anchor} and put it into the {container}"
      - "the {obj} that sits {relation} the {anchor} should go into the {container}"
    slots: {relation: relation}
    example: {obj: green star, relation: to the right of, anchor: red heart, container: white pan}
    annotation: Resolve a spatial referring expression relative to an anchor and drop that object into the container.
    code: |
      obj = locate("the ${obj} ${relation} the ${anchor}")
      pick_place(obj, locate("the ${container}"))

  - id: knowledge_something
    task: knowledge
    templates:
      - "put something {fact} into the {container}"
      - "put an object that is {fact} into the {container}"
    slots: {fact: fact_np}
    example: {fact: edible, container: bowl}
    annotation: Find an object by what it is or what it can do (common-sense knowledge) and put it into a container.
    code: |
      obj = detect("something ${fact}")[0]
      container = detect("the ${container}")[0]
      pick_place(obj, container)

  - id: knowledge_thing_that
    task: knowledge
    templates:
      - "put the thing that {fact} into the {container}"
      - "put something that {fact} into the {container}"
    slots: {fact: fact_vp}
    example: {fact: can cut things, container: wooden plate}
    annotation: Ground a description by function or common-sense property and move that object into the container.
    code: |
      obj = locate("the thing that ${fact}")
      pick_place(obj, locate("the ${container}"))

  # --------------------------------------------------------------- distractors
  - id: kitchen_wipe_table
    task: kitchen_cleaning
    distractor: true
    templates: ["wipe the {surface} with the {tool}"]
    example: {surface: table, tool: sponge}
    annotation: Grasp a cleaning tool and sweep it back and forth over a surface.
    code: |
      tool = detect("the ${tool}")[0]
      area = detect("the ${surface}")[0]
      for step in range(3):
          pick_place(tool, Point(area.x1, area.center.y))
          pick_place(Point(area.x1, area.center.y), Point(area.x2, area.center.y))

  - id: kitchen_dishes_to_sink
    task: kitchen_cleaning
    distractor: true
    templates: ["put all the dirty {items} into the {sink}"]
    example: {items: cups, sink: sink}
    annotation: Collect the dirty dishes from the counter and put them into the sink for washing.
    code: |
      sink = detect("the ${sink}")[0]
      for item in detect("the dirty ${items}"):
          pick_place(item, sink)

  - id: drawer_open
    task: drawer_opening
    distractor: true
    templates: ["open the {drawer}"]
    example: {drawer: top drawer}
    annotation: Grasp the drawer handle and pull it outwards to open the drawer.
    code: |
      handle = detect("the handle of the ${drawer}")[0]
      pull(handle, distance=0.2)

  - id: drawer_close_after_putting
    task: drawer_opening
    distractor: true
    templates: ["put the {obj} in the drawer and close the drawer"]
    example: {obj: spoon}
    annotation: Place an item inside an open drawer and push the drawer shut.
    code: |
      drawer = detect("the open drawer")[0]
      pick_place(detect("the ${obj}")[0], drawer)
      push(detect("the drawer front")[0], distance=0.2)

  - id: navigate_to_room
    task: navigation
    distractor: true
    templates: ["go to the {room} and find the {obj}"]
    example: {room: kitchen, obj: fridge}
    annotation: Drive the mobile base to a room and look around until the object is seen.
    code: |
      navigate_to("${room}")
      while not detect("the ${obj}"):
          turn_base(30)

  - id: navigate_follow
    task: navigation
    distractor: true
    templates: ["follow the {person} to the {place}"]
    example: {person: person in red, place: door}
    annotation: Keep a person in view and move the base behind them until the destination is reached.
    code: |
      while not at_location("${place}"):
          person = detect("the ${person}")[0]
          move_towards(person.center)

  - id: sort_by_size
    task: sorting_by_size
    distractor: true
    templates: ["sort the {objs} from smallest to largest"]
    example: {objs: blocks}
    annotation: Arrange objects in a row ordered by their size, smallest first.
    code: |
      items = sorted(detect("the ${objs}"), key=lambda b: b.width * b.height)
      for i, item in enumerate(items):
          pick_place(item, Point(100 + 60 * i, 400))

  - id: sort_big_small
    task: sorting_by_size
    distractor: true
    templates: ["put the large {objs} into the {left} and the small ones into the {right}"]
    example: {objs: balls, left: left basket, right: right basket}
    annotation: Split objects by size into two containers.
    code: |
      items = detect("the ${objs}")
      mean = sum(b.width for b in items) / len(items)
      for item in items:
          target = "${left}" if item.width > mean else "${right}"
          pick_place(item, detect("the " + target)[0])

  - id: stack_blocks
    task: stacking
    distractor: true
    templates: ["stack the {top} on top of the {bottom}"]
    example: {top: red block, bottom: green block}
    annotation: Put one block exactly on top of another one to build a stack.
    code: |
      top = detect("the ${top}")[0]
      bottom = detect("the ${bottom}")[0]
      pick_place(top, bottom)

  - id: stack_tower
    task: stacking
    distractor: true
    templates: ["build a tower out of all the {objs}"]
    example: {objs: blocks}
    annotation: Stack all the blocks into a single tower, largest at the bottom.
    code: |
      blocks = sorted(detect("the ${objs}"), key=lambda b: -b.width)
      for upper, lower in zip(blocks[1:], blocks):
          pick_place(upper, lower)

  - id: pour_water
    task: pouring
    distractor: true
    templates: ["pour the {liquid} from the {source} into the {target}"]
    example: {liquid: water, source: bottle, target: mug}
    annotation: Lift the container, tilt it above the target vessel to pour, then put it back.
    code: |
      source = detect("the ${source}")[0]
      target = detect("the ${target}")[0]
      pick_place(source, target.center)
      tilt(source, 90)

  - id: push_object
    task: pushing
    distractor: true
    templates: ["push the {obj} to the {side} edge of the table"]
    example: {obj: box, side: left}
    annotation: Push an object along the table surface without lifting it.
    code: |
      obj = detect("the ${obj}")[0]
      push(obj, direction="${side}", distance=0.3)

  - id: sweep_into_zone
    task: sweeping
    distractor: true
    templates: ["sweep the {objs} into the {zone} without exceeding the {line}"]
    example: {objs: dice, zone: three-sided rectangle, line: line}
    annotation: Use a spatula to sweep small objects into a goal zone while staying behind a boundary.
    code: |
      zone = detect("the ${zone}")[0]
      for obj in detect("the ${objs}"):
          sweep(obj, zone)

  - id: hand_over
    task: handover
    distractor: true
    templates: ["bring me the {obj}"]
    example: {obj: water bottle}
    annotation: Pick an object and hand it over to the person.
    code: |
      obj = detect("the ${obj}")[0]
      hand = detect("the person's hand")[0]
      pick_place(obj, hand)

  - id: throw_trash
    task: tidying
    distractor: true
    templates: ["throw the {trash} into the {bin}"]
    example: {trash: empty can, bin: trash bin}
    annotation: Pick up the rubbish and drop it in the bin.
    code: |
      bin_box = detect("the ${bin}")[0]
      for item in detect("the ${trash}"):
          pick_place(item, bin_box)

  - id: arrange_line
    task: arranging
    distractor: true
    templates: ["arrange the {objs} in a straight line"]
    example: {objs: cups}
    annotation: Place objects one after another along a straight horizontal line.
    code: |
      for i, obj in enumerate(detect("the ${objs}")):
          pick_place(obj, Point(120 + 70 * i, 300))

  - id: arrange_circle
    task: arranging
    distractor: true
    templates: ["place the {objs} in a circle around the {center}"]
    example: {objs: apples, center: plate}
    annotation: Put objects evenly around a centre object to form a circle.
    code: |
      center = detect("the ${center}")[0].center
      items = detect("the ${objs}")
      for i, obj in enumerate(items):
          pick_place(obj, Point(center.x + 80 * cos_deg(360 * i / len(items)), center.y + 80 * sin_deg(360 * i / len(items))))

  - id: rearrange_goal_image
    task: rearranging
    distractor: true
    templates: ["rearrange the objects to match this {scene}"]
    example: {scene: goal image}
    annotation: Move each object to where it appears in a goal scene image.
    code: |
      for name, goal in goal_positions("${scene}").items():
          pick_place(detect("the " + name)[0], goal)

  - id: water_plant
    task: household
    distractor: true
    templates: ["water the {plant} with the {can}"]
    example: {plant: plant on the windowsill, can: watering can}
    annotation: Pick up the watering can, hold it over the plant and tilt it.
    code: |
      can = detect("the ${can}")[0]
      plant = detect("the ${plant}")[0]
      pick_place(can, plant.center)
      tilt(can, 60)

  - id: press_button
    task: household
    distractor: true
    templates: ["press the {button} to turn on the {device}"]
    example: {button: green button, device: lamp}
    annotation: Move the gripper onto a button and press it down.
    code: |
      button = locate("the ${button}")
      press(button)

  - id: fold_towel
    task: cloth_folding
    distractor: true
    templates: ["fold the {cloth} in half"]
    example: {cloth: towel}
    annotation: Grasp one edge of a cloth and lay it over the opposite edge.
    code: |
      cloth = detect("the ${cloth}")[0]
      pick_place(Point(cloth.x1, cloth.center.y), Point(cloth.x2, cloth.center.y))

  - id: count_objects
    task: counting
    distractor: true
    templates: ["how many {objs} are on the table"]
    example: {objs: red objects}
    annotation: Count the objects of a kind in the scene and report the number.
    code: |
      print(len(detect("the ${objs}")))

# Demonstration programs of the RAMP codebase (see ramp_lite/codebase.py).
#
# Each program: id, task (a task of the suite, or a distractor's domain with
# distractor: true), templates (instruction phrasings with {slot} fields; the first
# is canonical), slots (the kind of each slot, see ramp_lite/grammar.py: object (the
# default), objects, relation, direction, attribute, fact_np, fact_vp, and the pattern kinds
# number, text, word, adverb (may be empty), quantity, sweep_rule, placements, turn),
# example (slot values used to show the demonstration; default: the first fill),
# annotation (one line on what the program does) and code, where ${slot} marks where a
# slot's value goes (object values come without their article: the code says "the ${obj}").
#
# fills: slot values of each kind that every suite demonstration is indexed with (its
# templates filled with the i-th value of each pool, the k-th slot of a kind taking the
# (i + k)-th value), instead of its own example. All demonstrations share these words, so
# retrieval goes by the wording of the instruction, not by an object name one example
# happens to use. Distractors are indexed with their own example. The attribute pool holds
# the same_shape words only: filled with "texture" a same_shape demonstration would be indexed
# as the same_texture task; likewise the sweep_rule pool holds "exceeding" only (filled with
# "touching" the sweep_without_exceeding demonstration reads exactly as sweep_without_touching's).
# A program's own `fills: {slot: [values]}` replace the pool for those slots (slots given the
# same list share it as the slots of a kind share a pool): the made-up names and adjectives of
# novel_noun, novel_adj and novel_adj_and_noun are made-up words, not the word pool's colors (a
# color in a name slot, "this is a red red block", reads as an object's description).

fills:
  object: [red block, green bowl, striped cross, white plate]
  objects: [red block and green bowl, green bowl and striped cross, "striped cross, white plate and red block", white plate and red block]
  number: ["90", "45", "150", "30"]
  relation: [left of, right of, in front of, behind]
  direction: [left, right, north, south, east, west]
  attribute: [profile, shape]
  fact_np: [edible, to cut with, to write with, i can eat]
  fact_vp: [can be eaten, tightens screws, is used for writing, can cut things]
  word: [red, green, dax, blicket]
  adverb: ["", less]
  quantity: [all, any, one, two]
  sweep_rule: [exceeding]
  placements: ["scene with the red block at 60 100 and the green bowl at 120 90",
               "frame with the striped cross at 90 130 and the white plate at 150 80",
               "frame with the red block at 110 70",
               "scene with the green bowl at 70 140 and the red block at 160 110"]
  turn: [the red block turned 40 degrees, the red block turned 130 degrees, the striped cross turned 300 degrees,
         the striped cross turned 30 degrees]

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
    example: {obj: blue heart, container: yellow plate}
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
    example: {objs: red block and green cross, container: white bowl}
    annotation: Put each of several named objects into one named container.
    code: |
      container = detect("the ${container}")[0]
      for name in ${objs}:
          pick_place(detect("the " + name)[0], container)

  - id: scene_understanding
    task: scene_understanding
    templates:
      - "put the {texture} object in {scene} into the {base_texture} object"
    slots: {texture: word, scene: placements, base_texture: word}
    example: {texture: red, scene: "scene with the red letter e at 70 112 and the green cross at 150 90", base_texture: purple}
    annotation: Find the object of the asked color among the objects of the scene picture and put it into the object of the other color.
    code: |
      for item in "${scene}".split(" and "):
          name = item.split(" at ")[0].split("the ", 1)[1]
          if "${texture}" in name.split():
              pick_place(locate("the " + name), locate("the ${base_texture} object"))

  - id: rotate_by_degrees
    task: rotate
    templates:
      - "rotate the {obj} by {angle} degrees"
      - "rotate the {obj} {angle} degrees"
    slots: {angle: number}
    example: {obj: orange letter e, angle: "120"}
    annotation: Rotate one named object in place, clockwise, by a given angle in degrees.
    code: |
      obj = detect("the ${obj}")[0]
      rotate(obj, -(${angle}))

  - id: rotate_turn
    task: rotate
    templates:
      - "turn the {obj} by {angle} degrees"
      - "spin the {obj} {angle} degrees"
      - "give the {obj} a {angle} degree turn"
    slots: {angle: number}
    example: {obj: purple letter m, angle: "45"}
    annotation: Turn an object clockwise around its vertical axis by an angle in degrees.
    code: |
      obj = locate("the ${obj}")
      rotate(obj, -(${angle}))

  - id: rearrange_to_scene
    task: rearrange
    templates:
      - "rearrange to this {scene}"
    slots: {scene: placements}
    example: {scene: "scene with the red heart at 80 120 and the yellow l-block at 140 96"}
    annotation: Move every object of the goal scene picture to the place it has there.
    code: |
      for item in "${scene}".split(" and "):
          name, where = item.split(" at ")
          x, y = where.split()
          pick_place(locate("the " + name.split("the ", 1)[1]), Point(float(x), float(y)))

  - id: rearrange_then_restore
    task: rearrange_then_restore
    templates:
      - "rearrange objects to this setup {scene} and then restore"
    slots: {scene: placements}
    example: {scene: "scene with the green letter t at 96 130 and the pink ring at 150 84"}
    annotation: Remember where the objects of the goal scene stand, move them to their places in the scene, then put each back.
    code: |
      moved = []
      for item in "${scene}".split(" and "):
          name, where = item.split(" at ")
          query = "the " + name.split("the ", 1)[1]
          start = locate(query)
          x, y = where.split()
          pick_place(locate(query), Point(float(x), float(y)))
          moved.append([query, start])
      for query, start in moved:
          pick_place(locate(query), start)

  - id: novel_adj
    task: novel_adj
    templates:
      - "{blicker1} is {adj} than {less1} {blicker2} is {adj} than {less2} {blicker3} is {adj} than {less3} put the {adv} {adj} {obj} into the {base}"
    slots: {adj: word, adv: adverb}
    fills: {adj: [daxer, blicker, modier, kobar]}
    example: {blicker1: small red heart, less1: large red heart, blicker2: small green cross, less2: large green cross,
              blicker3: small yellow block, less3: large yellow block, adj: daxer, adv: "", obj: letter e, base: blue bowl}
    annotation: Read from the example pairs whether the made-up adjective means smaller or larger, then put the object of that size into the container.
    code: |
      smaller = "${blicker1}".split()[0] in ["small", "little"]
      if "${adv}" == "less":
          smaller = not smaller
      size = "small" if smaller else "large"
      pick_place(locate("the " + size + " ${obj}"), locate("the ${base}"))

  - id: novel_noun
    task: novel_noun
    templates:
      - "this is a {obj_noun} {obj} this is a {base_noun} {container} put a {obj_noun} into a {base_noun}"
      - "this is a {base_noun} {container} this is a {obj_noun} {obj} put a {obj_noun} into a {base_noun}"
    slots: {obj_noun: word, base_noun: word}
    fills: {obj_noun: [dax, blicket, wug, zup], base_noun: [dax, blicket, wug, zup]}
    example: {obj_noun: dax, obj: heart, base_noun: blicket, container: bowl}
    annotation: Learn which object each made-up name stands for, then put the named object into the named container.
    code: |
      pick_place(locate("the ${obj}"), locate("the ${container}"))

  - id: novel_adj_and_noun
    task: novel_adj_and_noun
    templates:
      - "this is a {obj_noun} {obj} this is a {base_noun} {container} {blicker1} is {adj} than {less1} {blicker2} is {adj} than {less2} {blicker3} is {adj} than {less3} put the {adv} {adj} {obj_noun} into the {base_noun}"
      - "this is a {base_noun} {container} this is a {obj_noun} {obj} {blicker1} is {adj} than {less1} {blicker2} is {adj} than {less2} {blicker3} is {adj} than {less3} put the {adv} {adj} {obj_noun} into the {base_noun}"
    slots: {obj_noun: word, base_noun: word, adj: word, adv: adverb}
    fills: {obj_noun: [dax, blicket, wug, zup], base_noun: [dax, blicket, wug, zup], adj: [daxer, blicker, modier, kobar]}
    example: {obj_noun: wug, obj: cross, base_noun: zup, container: square, blicker1: large red heart, less1: small red heart,
              blicker2: large green ring, less2: small green ring, blicker3: large white block, less3: small white block,
              adj: kobar, adv: less}
    annotation: Learn the made-up names and whether the made-up adjective means smaller or larger, then put the object of that size into the container.
    code: |
      smaller = "${blicker1}".split()[0] in ["small", "little"]
      if "${adv}" == "less":
          smaller = not smaller
      size = "small" if smaller else "large"
      pick_place(locate("the " + size + " ${obj}"), locate("the ${container}"))

  - id: twist
    task: twist
    templates:
      - "twist is defined as rotating object a specific angle for examples from {before1} to {after1} from {before2} to {after2} from {before3} to {after3} now twist all {texture} objects"
    slots: {before1: turn, after1: turn, before2: turn, after2: turn, before3: turn, after3: turn, texture: word}
    example: {before1: the red heart turned 40 degrees, after1: the red heart turned 10 degrees,
              before2: the green letter v turned 300 degrees, after2: the green letter v turned 270 degrees,
              before3: the yellow l-block turned 90 degrees, after3: the yellow l-block turned 60 degrees, texture: blue}
    annotation: Read the angle of the made-up verb from the before and after pictures, then turn every object of the color by it.
    code: |
      angle = float("${after1}".split()[-2]) - float("${before1}".split()[-2])
      for obj in detect("every ${texture} object"):
          rotate(obj, angle)

  - id: follow_order
    task: follow_order
    templates:
      - "stack objects in this order {frame1} {frame2} {frame3}"
    slots: {frame1: placements, frame2: placements, frame3: placements}
    example: {frame1: "frame with the red cross at 60 110 and the green cross at 112 112",
              frame2: "frame with the red cross at 112 108 and the green cross at 112 112",
              frame3: "frame with the red cross at 112 108 and the green cross at 160 114"}
    annotation: Compare each frame with the one before and move the object that changed place to where the frame shows it.
    code: |
      def objects(frame):
          return [item.split("the ", 1)[1] for item in frame.split(" and ")]
      frames = [objects("${frame1}"), objects("${frame2}"), objects("${frame3}")]
      for before, after in zip(frames, frames[1:]):
          for item in after:
              if item not in before:
                  name, where = item.split(" at ")
                  x, y = where.split()
                  pick_place(locate("the " + name), Point(float(x), float(y)))

  - id: follow_motion
    task: follow_motion
    templates:
      - "follow this motion for {obj} {frame1} {frame2} {frame3}"
    slots: {frame1: placements, frame2: placements, frame3: placements}
    example: {obj: red heart, frame1: "frame with the red heart at 60 110 and the blue ring at 112 112",
              frame2: "frame with the red heart at 150 100 and the blue ring at 112 112",
              frame3: "frame with the red heart at 120 150 and the blue ring at 112 112"}
    annotation: Move the object through the places the frames show it at, one frame after the other.
    code: |
      for frame in ["${frame2}", "${frame3}"]:
          for item in frame.split(" and "):
              name, where = item.split(" at ")
              if name.split("the ", 1)[1] == "${obj}":
                  x, y = where.split()
                  pick_place(locate("the ${obj}"), Point(float(x), float(y)))

  - id: sweep_without_exceeding
    task: sweep_without_exceeding
    templates:
      - "sweep {quantity} {swept} into {bounds} without {rule} {constraint}"
    slots: {quantity: quantity, rule: sweep_rule}
    example: {quantity: two, swept: red block, bounds: blue three-sided rectangle, rule: exceeding, constraint: gray line}
    annotation: Push as many blocks as asked with the spatula into the zone, short of the line when it lies inside the zone and around it when it lies in the way.
    code: |
      zone = detect("the ${bounds}")[0]
      line = detect("the ${constraint}")[0]
      blocks = detect("every ${swept}")
      count = len(blocks) if "${quantity}" == "all" else {"any": 1, "one": 1, "two": 2, "three": 3}["${quantity}"]
      far = zone.y1
      if zone.y1 < line.center.y < zone.y2:
          far = line.y2
      chosen = sorted(blocks[:count], key=lambda b: b.center.x)
      for i, block in enumerate(chosen):
          goal = Point(zone.x1 + (i + 1) * zone.width / (len(chosen) + 1), (far + zone.y2) / 2)
          sweep(block, goal, avoid=line)

  - id: sweep_without_touching
    task: sweep_without_touching
    templates:
      - "sweep {quantity} {swept} into {bounds} without touching {constraint}"
    slots: {quantity: quantity}
    example: {quantity: all, swept: green block, bounds: white three-sided rectangle, constraint: cyan line}
    annotation: Push the asked blocks with the spatula into the zone, going around the line that lies in the way.
    code: |
      zone = detect("the ${bounds}")[0]
      line = detect("the ${constraint}")[0]
      blocks = detect("every ${swept}")
      count = len(blocks) if "${quantity}" == "all" else {"any": 1, "one": 1, "two": 2, "three": 3}["${quantity}"]
      for i, block in enumerate(sorted(blocks[:count], key=lambda b: b.center.x)):
          sweep(block, Point(zone.x1 + (i + 1) * zone.width / (count + 1), zone.center.y), avoid=line)

  - id: same_texture
    task: same_texture
    templates:
      - "put all objects with the same texture as {base} into it"
    example: {base: blue striped bowl}
    annotation: Put every object that has the texture of the textured container into that container.
    code: |
      container = locate("the ${base}")
      for obj in detect_same("texture", "the ${base}"):
          pick_place(obj, container)

  - id: same_shape_profile
    task: same_shape
    templates:
      - "put all objects with the same {attribute} as {base} into it"
      - "gather everything with the same {attribute} as {base} and put it into it"
    slots: {attribute: attribute}
    example: {attribute: profile, base: purple square}
    annotation: Find every object that shares the attribute (profile, shape, color or texture) with the container and put each into it.
    code: |
      container = locate("the ${base}")
      for obj in detect_same("${attribute}", "the ${base}"):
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
    example: {ref: blue cross, container: red plate}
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
    example: {ref: polka-dot heart, container: wooden plate}
    annotation: Move all objects whose surface pattern matches the reference object into the container.
    code: |
      container = locate("the ${container}")
      for obj in detect_same("texture", "the ${ref}"):
          pick_place(obj, container)

  - id: same_shape_into_it
    task: same_shape
    templates:
      - "put all objects with the same shape as the {ref} into it"
      - "put every object shaped like the {ref} into it"
    example: {ref: green square}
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
      - "first put {obj} into {container} then put the object that was previously at its {direction} into the same {container}"
      - "first put the {obj} into the {container}, then put the object that was previously at its {direction} into the same {container}"
    slots: {direction: direction}
    example: {obj: red block, container: green bowl, direction: north}
    annotation: Remember the neighbour of an object before moving it, put the object into a container, then put the old neighbour into the same container.
    code: |
      relation = {"north": "behind", "back": "behind", "south": "in front of", "front": "in front of",
                  "east": "to the right of", "right": "to the right of", "west": "to the left of",
                  "left": "to the left of"}["${direction}"]
      neighbor = locate("the object " + relation + " the ${obj}")
      container = locate("the ${container}")
      pick_place(locate("the ${obj}"), container)
      pick_place(neighbor, container)

  - id: manipulate_old_neighbor_next
    task: manipulate_old_neighbor
    templates:
      - "put the {obj} into the {container} and then put its old {direction} neighbor into the same {container}"
      - "put the {obj} into the {container}, then move the object previously at its {direction} into the same {container}"
    slots: {direction: direction}
    example: {obj: blue cylinder, container: red plate, direction: left}
    annotation: Move an object into a container and afterwards move the object that used to be beside it into the same container.
    code: |
      relation = {"north": "behind", "back": "behind", "south": "in front of", "front": "in front of",
                  "east": "to the right of", "right": "to the right of", "west": "to the left of",
                  "left": "to the left of"}["${direction}"]
      neighbor = detect("the object " + relation + " the ${obj}")[0]
      container = detect("the ${container}")[0]
      pick_place(detect("the ${obj}")[0], container)
      pick_place(neighbor, container)

  - id: pick_in_order_then_restore
    task: pick_in_order_then_restore
    templates:
      - "put the {obj} into the {first} then the {second} and finally restore it into its original container"
      - "put {obj} into {first} then {second} finally restore it into its original container"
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
    example: {obj: green cross, first: wooden square, second: white bowl}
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
    example: {obj: blue cylinder, container: wooden square}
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
    example: {obj: green ring, relation: to the right of, anchor: red heart, container: white plate}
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

# Rules of the offline instruction rewriter (ramp_lite/rewriter.py).
#
# Applied in this order on the lowercased instruction, always on whole words:
#   1. replace: phrase -> canonical phrase, e.g. verbs and spellings; at each place
#      the longest phrase wins, and passes repeat while one rule enables another;
#   2. drop: filler phrases that carry no action or object (longest first);
# then punctuation other than ' - . and braces is removed and spaces collapsed.
# Templates of the codebase go through the same rules, so a paraphrase and the
# template it came from meet in one canonical form.

replace:
  # politeness wrappers that end in a verb keep the verb
  "would you mind putting": put
  "would you mind placing": put
  "would you mind moving": put
  "would you mind rotating": rotate
  "would you mind turning": rotate
  # verbs of the suite (and their -ing forms)
  putting: put
  placing: put
  place: put
  move: put
  moving: put
  drop: put
  dropping: put
  set: put
  transfer: put
  relocate: put
  deposit: put
  "pick up and put": put
  "pick up and place": put
  "grab and put": put
  "take and put": put
  rotating: rotate
  turn: rotate
  turning: rotate
  spin: rotate
  spinning: rotate
  twist: rotate
  "°": " degrees"
  "degree": degrees
  "deg": degrees
  # containers: "in the bowl", "inside the bowl" -> "into the bowl"; relations kept
  "in the middle of": in the middle of
  "in the middle": in the middle
  "in the center of": in the center of
  "in the": into the
  "inside the": into the
  "onto the": into the
  "to the inside of the": into the
  # spellings and synonyms of attributes
  colour: color
  coloured: colored
  "same colour": same color
  "same form": same shape
  "same pattern": same texture
  # quantifiers
  "all of the objects": all objects
  "all the objects": all objects
  "every object": all objects
  "each object": all objects
  "all items": all objects
  "all the items": all objects
  "objects that have": objects with
  "objects that has": objects with
  "objects which have": objects with
  "an object that": something that
  "an item that": something that
  "a thing that": something that
  "an object which": something that
  "objects having": objects with
  "that share the same": with the same
  "sharing the same": with the same
  # sequence words
  "after that": then
  "afterwards": then
  "and then": then
  "lastly": finally
  "and finally": finally
  "and lastly": finally
  "at the end": finally

drop:
  - "put them there"
  - "put it there"
  - "if it's not too much trouble"
  - "if it is not too much trouble"
  - "if you don't mind"
  - "if you do not mind"
  - "when you get a chance"
  - "when you have a moment"
  - "as soon as possible"
  - "would you be so kind as to"
  - "be so kind as to"
  - "i would like you to"
  - "i'd like you to"
  - "i want you to"
  - "i need you to"
  - "i'd like to ask you to"
  - "could you please"
  - "can you please"
  - "would you please"
  - "could you"
  - "can you"
  - "would you"
  - "will you"
  - "go ahead and"
  - "please"
  - "kindly"
  - "for me"
  - "thank you"
  - "thanks"
  - "hey robot"
  - "robot"
  - "hey"
  - "now"
  - "carefully"
  - "gently"
  - "quickly"
  - "slowly"
  - "just"
  - "okay"
  - "ok"

# Referring-expression templates, words and knowledge phrases (data, not code).
#
# Template text syntax:
#   {slot}     filled from the program's parameters (slot names below)
#   [text]     optional part (rendered half of the time)
#   (a|b|c)    one of the alternatives
# Slots: target / anchor / anchor2 (a singular description such as "small red striped cube"),
# targets / anchors (plural description), size, attr, rel, ord, side, extreme, count,
# fact_np, fact_vp, category, categories.
# `builder` names the program the template's text describes (see gcmp/data_gen/expressions.py);
# `type` is the dataset's reference type. Ids are stable: data configs hold templates out by id.
# Every rendered variant must parse back through resolve() to the program's answer: the
# generator drops any text that does not (counted in `gcmp-data stats`). Wording agrees with
# the answer: text whose head is singular ("the X", "something ...", "anything ...") is only
# kept for at most one target; "all", "every", "each", "everything" and "what" go with any number.

templates:
  # simple: attribute words that name exactly one object
  - {id: simple_the, type: simple, builder: unique_desc, text: "the {target}"}
  - {id: simple_table, type: simple, builder: unique_desc, text: "the {target} (on|lying on) the table"}
  - {id: simple_that, type: simple, builder: unique_desc, text: "that {target}"}
  - {id: simple_see, type: simple, builder: unique_desc, text: "the {target} [that ]you can see"}
  - {id: simple_bare, type: simple, builder: unique_desc, text: "{target}"}   # VIMA-style, no article

  # attribute: size contrast, whole attribute classes, counts, shared attributes
  - {id: attr_size, type: attribute, builder: size_desc, text: "the {target}"}
  - {id: attr_size_one, type: attribute, builder: size_desc, text: "the {size} one (of|among) the {targets}"}
  - {id: attr_all, type: attribute, builder: all_desc, text: "all [of ]the {targets}"}
  - {id: attr_every, type: attribute, builder: all_desc, text: "(every|each) {target}"}
  - {id: attr_count, type: attribute, builder: count_desc, text: "the {count} {targets}"}
  - {id: attr_same_all, type: attribute, builder: same_all, text: "all (objects|things) with the same {attr} as the {anchor}"}
  - {id: attr_same_every, type: attribute, builder: same_all, text: "everything that (has|shares) the same {attr} as the {anchor}"}
  - {id: attr_same_one, type: attribute, builder: same_one, text: "the {target} with the same {attr} as the {anchor}"}
  - {id: attr_same_that, type: attribute, builder: same_one, text: "the {target} that (has|shares) the same {attr} as the {anchor}"}

  # spatial: directions, nearest, ordinals, between and middle
  - {id: spatial_rel, type: spatial, builder: relate, text: "the {target} {rel} the {anchor}"}
  - {id: spatial_rel_that, type: spatial, builder: relate, text: "the {target} (that is|which is|located) {rel} the {anchor}"}
  - {id: spatial_rel_all, type: spatial, builder: relate_all, text: "all [of ]the {targets} {rel} the {anchor}"}
  - {id: spatial_rel_every, type: spatial, builder: relate_all, text: "(every|each) {target} [that is ]{rel} the {anchor}"}
  - {id: spatial_on_top, type: spatial, builder: on_top, text: "the {target} (on top of|lying on top of|stacked on) the {anchor}"}
  - {id: spatial_nearest, type: spatial, builder: nearest, text: "the {target} (nearest|closest) to the {anchor}"}
  - {id: spatial_nearest_that, type: spatial, builder: nearest, text: "the {target} that is (nearest|closest) to the {anchor}"}
  - {id: spatial_ordinal, type: spatial, builder: ordinal, text: "the {ord} {target} from the {side}"}
  - {id: spatial_ordinal_counting, type: spatial, builder: ordinal, text: "the {ord} {target} counting from the {side}"}
  - {id: spatial_extreme, type: spatial, builder: ordinal, text: "the {extreme} {target}"}
  - {id: spatial_between, type: spatial, builder: between, text: "the {target} between the {anchor} and the {anchor2}"}
  - {id: spatial_between_that, type: spatial, builder: between, text: "the {target} (that is|which is|located) between the {anchor} and the {anchor2}"}
  - {id: spatial_middle, type: spatial, builder: middle, text: "the {target} in the middle"}
  - {id: spatial_middle_of, type: spatial, builder: middle_of, text: "the {target} in the middle of the {anchors}"}

  # knowledge: affordances, uses and categories
  - {id: know_np, type: knowledge, builder: fact_all, text: "{fact_np}"}
  - {id: know_all, type: knowledge, builder: fact_all, text: "(everything|anything) that {fact_vp}"}
  - {id: know_that, type: knowledge, builder: fact_one, text: "the (object|thing) that {fact_vp}"}
  - {id: know_category_that, type: knowledge, builder: category_fact_one, text: "the {category} that {fact_vp}"}
  - {id: know_category, type: knowledge, builder: category_one, text: "the {category}"}
  - {id: know_category_all, type: knowledge, builder: category_all, text: "all [of ]the {categories}"}

# Words. A value not listed renders as its name with "_" read as a space ("letter_A" -> "letter A").
words:
  color:
    red: [red]
    green: [green]
    blue: [blue]
    yellow: [yellow]
    purple: [purple]
    orange: [orange]
    pink: [pink]
    cyan: [cyan]
    white: [white]
    black: [black]
    brown: [brown]
    gray: [gray, grey]
  texture:            # adjectives; "plain" is never said
    stripes: [striped]
    polka_dot: [polka-dot, polka dot, dotted]
    checker: [checkered]
    swirl: [swirly]
    wood: [wooden]
    granite: [granite]
  size:
    small: [small, little]
    large: [large, big]
  shape:              # nouns (the object's `shape` field)
    block: [block, cube]
    cylinder: [cylinder]
    sphere: [sphere, ball]
    bowl: [bowl]
    star: [star]
    heart: [heart]
    hexagon: [hexagon]
    pentagon: [pentagon]
    triangle: [triangle]
    cross: [cross]
    diamond: [diamond]
    ring: [ring]
    L_block: [L-block]
    cup: [cup, mug]
    apple: [apple]
    banana: [banana]
    bottle: [bottle]
    hammer: [hammer]
    screwdriver: [screwdriver]
    knife: [knife]
    book: [book]
    spoon: [spoon]
  generic: [object, thing]      # the noun when a description names no shape
  category:           # `category` values; "shape" is not a category anyone asks for
    fruit: [fruit, piece of fruit]
    tool: [tool]
    container: [container]
    utensil: [utensil, kitchen utensil]
    stationery: [stationery item]
  attr:
    color: [color, colour]
    shape: [shape]
    texture: [texture, pattern]
    profile: [profile]
  rel:
    left_of: [left of, to the left of, on the left side of]
    right_of: [right of, to the right of, on the right side of]
    in_front_of: [in front of]
    behind: [behind, in back of]
  side:
    left: [left]
    right: [right]
  extreme:
    left: [leftmost]
    right: [rightmost]
  ord: [first, second, third]   # k = 1, 2, 3
  count: [two, three, four, five]   # n = 2, 3, 4, 5

# Plurals that the English rules (add -s, -es after s/x/z/ch/sh, -ies after consonant + y) get wrong.
plurals:
  knife: knives
  piece of fruit: pieces of fruit
  fruit: fruits
  stationery item: stationery items

# Knowledge facts (ids in the catalogue's `facts`): a whole noun phrase (np) and a relative
# clause that follows "the object that" (vp). A fact of a scene that is not listed is not asked.
facts:
  edible:
    np: [something I can eat, something edible, something to eat]
    vp: [I can eat, can be eaten, is edible]
  can_cut:
    np: [something I can cut with, something to cut with, something sharp for cutting]
    vp: [can cut things, I can cut with, is used for cutting]
  holds_liquid:
    np: [something that can hold water, something I could pour water into]
    vp: [can hold liquid, holds water]
  fixes_screws:
    np: [something to tighten a screw with, what I would use to fix a loose screw]
    vp: [tightens screws, fixes a loose screw]
  drives_nails:
    np: [something to drive a nail with, what I would use to hammer in a nail]
    vp: [drives nails, can hammer in a nail]
  for_reading:
    np: [something I can read, something to read]
    vp: [I can read, is for reading]
  for_stirring:
    np: [something to stir my coffee with, what I could stir soup with]
    vp: [is used for stirring, can stir soup]
  for_writing:
    np: [something to write with, what I could write with]
    vp: [I can write with, is used for writing]
  for_drinking:
    np: [what I could drink water from, something to drink from]
    vp: [I can drink from, is for drinking]
  for_cooking:
    np: [something to cook with, something I can fry an egg in]
    vp: [is used for cooking, I can cook with]

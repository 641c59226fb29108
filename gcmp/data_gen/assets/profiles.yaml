# Profiles: the outline of an object seen from above, VIMA-Bench's "same profile" (same_shape task),
# an attribute of the expression engine ("all objects with the same profile as the red block").
# Shapes (the catalogues' `shape` words) whose profile is square; every other shape is round.
square: [block, square, pallet]

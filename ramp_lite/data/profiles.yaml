# Profiles: the outline of an object seen from above, VIMA-Bench's "same profile" (same_shape task).
# Shapes (the catalogue's `shape` words) whose profile is square; every other shape is round.
square: [block, square, pallet]

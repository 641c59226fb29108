# Assets of the ramp_lite task suite that the data engine's built-in catalogue lacks
# (loaded with it through Catalogue.load(extra=[...]) by ramp_lite/tasks.py; same format as
# gcmp/data_gen/assets/catalogue.yaml). They stand in for VIMA-Bench objects:
#   square, pallet          VIMA's "square" and "pallet" base objects (flat trays)
#   letter_R                VIMA's "letter R", the held-out asymmetric object of level L3
#   three_sided_rectangle   the zone objects are swept into (sweep_* tasks); collides through its box parts
#   line                    the boundary line of sweep_* (a marking: seen, not felt)

sizes:
  tiny: 0.55   # VIMA's "small block" swept by the spatula

assets:
  square:
    kind: shape
    parts:
      - box: [0.036, 0.036, 0.002]
        pos: [0, 0, 0.002]
      - box: [0.036, 0.003, 0.006]
        pos: [0, 0.033, 0.006]
      - box: [0.036, 0.003, 0.006]
        pos: [0, -0.033, 0.006]
      - box: [0.003, 0.03, 0.006]
        pos: [0.033, 0, 0.006]
      - box: [0.003, 0.03, 0.006]
        pos: [-0.033, 0, 0.006]
  pallet:
    kind: shape
    parts:
      - box: [0.038, 0.038, 0.002]
        pos: [0, 0, 0.002]
      - box: [0.038, 0.006, 0.0015]
        pos: [0, 0.026, 0.0055]
      - box: [0.038, 0.006, 0.0015]
        pos: [0, 0, 0.0055]
      - box: [0.038, 0.006, 0.0015]
        pos: [0, -0.026, 0.0055]
  letter_R:
    kind: shape
    shape: letter R
    parts:
      - extrude: {polygon: {points: [[0, 0], [0.012, 0], [0.012, 0.05], [0, 0.05]]}, height: 0.015}
      - extrude: {polygon: {points: [[0.011, 0.024], [0.028, 0.024], [0.038, 0.031], [0.038, 0.043], [0.028, 0.05], [0.011, 0.05]]}, height: 0.015}
      - extrude: {polygon: {points: [[0.014, 0.026], [0.026, 0.026], [0.04, 0], [0.028, 0]]}, height: 0.015}
  three_sided_rectangle:   # open towards -y; at size small the inside is 15.4 x 11.8 cm
    kind: shape
    shape: three-sided rectangle
    parts:
      - box: [0.104, 0.004, 0.008]
        pos: [0, 0.076, 0.008]
      - box: [0.004, 0.076, 0.008]
        pos: [0.1, 0, 0.008]
      - box: [0.004, 0.076, 0.008]
        pos: [-0.1, 0, 0.008]
  line:                    # along x; 16 cm long at size small, 11 cm at size tiny
    kind: shape
    parts:
      - box: [0.1, 0.005, 0.0008]
        pos: [0, 0, 0.0008]

# gcmp asset catalogue: colors, textures, sizes and assets, as data.
#
# An asset is a list of parts. Each part names one geometry:
#   box: [hx, hy, hz]                      half sizes (m)
#   cylinder: {radius, half_height}        upright, centred
#   sphere: {radius}
#   extrude: {polygon: POLY, height}       2D outline extruded from z = 0 up
#            POLY = {regular: {sides, radius, rotation}} | {star: {points, outer, inner}}
#                 | {heart: {size}} | {cross: {arm, half_width}} | {arch: {width, height, radius}}
#                 | {points: [[x, y], ...]}
#   lathe: {profile: [[r, z], ...], segments, smooth}   revolved around z
#   tube: {path: [[x, y, z], ...], radius: r or [r, ...]}
#   file: path/to/mesh.obj (or .stl; relative to this YAML file), with optional scale
# and optionally pos: [x, y, z], euler: [rx, ry, rz] (degrees) and color: NAME for a
# part of fixed color (default: the object's sampled color). Assets are re-centred
# so the footprint centre is at x = y = 0 and the bottom at z = 0.
# Shapes default to category "shape", every color and every texture; everyday
# objects list their natural colors and textures. Shapes that are also things
# people use (bowl, pan, tray) keep every color and texture but have a category
# and facts like everyday objects. No name may be two concepts: a shape word,
# a category and a fact are checked apart when the catalogue loads.

colors:
  red: [0.85, 0.12, 0.10]
  green: [0.15, 0.65, 0.20]
  blue: [0.12, 0.30, 0.85]
  yellow: [0.95, 0.85, 0.10]
  orange: [0.98, 0.50, 0.05]
  purple: [0.55, 0.20, 0.75]
  pink: [0.98, 0.55, 0.72]
  brown: [0.50, 0.30, 0.12]
  white: [0.95, 0.95, 0.93]
  black: [0.07, 0.07, 0.08]
  gray: [0.55, 0.56, 0.58]
  cyan: [0.10, 0.80, 0.85]

sizes:
  small: 0.8
  large: 1.25

textures: [checker, granite, polka_dot, stripes, swirl, wood, zigzag]

# Table textures: a pattern mapped between two RGB tints.
table_textures:
  light_wood: {pattern: wood, dark: [0.55, 0.38, 0.22], light: [0.80, 0.63, 0.42]}
  dark_wood: {pattern: wood, dark: [0.30, 0.18, 0.10], light: [0.52, 0.34, 0.20]}
  granite: {pattern: granite, dark: [0.25, 0.25, 0.27], light: [0.72, 0.72, 0.70]}
  checker: {pattern: checker, dark: [0.45, 0.47, 0.50], light: [0.70, 0.72, 0.74]}
  slate: {pattern: granite, dark: [0.16, 0.19, 0.24], light: [0.42, 0.47, 0.52]}
  linen: {pattern: zigzag, dark: [0.74, 0.70, 0.62], light: [0.86, 0.83, 0.76]}

assets:
  block:
    kind: shape
    parts: [{box: [0.022, 0.022, 0.022]}]
  cylinder:
    kind: shape
    parts: [{cylinder: {radius: 0.022, half_height: 0.022}}]
  sphere:
    kind: shape
    parts: [{sphere: {radius: 0.024}}]
  cone:
    kind: shape
    parts: [{lathe: {profile: [[0, 0], [0.026, 0], [0, 0.048]]}}]
  pyramid:
    kind: shape
    parts: [{lathe: {profile: [[0, 0], [0.032, 0], [0, 0.04]], segments: 4}}]
  bowl:
    kind: shape
    category: container
    facts: [holds_food, holds_liquid]
    parts:
      - lathe: {profile: [[0, 0], [0.022, 0], [0.034, 0.010], [0.038, 0.026], [0.034, 0.026], [0.031, 0.013], [0.020, 0.004], [0, 0.004]]}
  ring:
    kind: shape
    parts: [{lathe: {profile: [[0.017, 0], [0.031, 0], [0.031, 0.012], [0.017, 0.012]]}}]
  star:
    kind: shape
    parts: [{extrude: {polygon: {star: {points: 5, outer: 0.036, inner: 0.016}}, height: 0.018}}]
  heart:
    kind: shape
    parts: [{extrude: {polygon: {heart: {size: 0.062}}, height: 0.018}}]
  hexagon:
    kind: shape
    parts: [{extrude: {polygon: {regular: {sides: 6, radius: 0.03, rotation: 0}}, height: 0.018}}]
  pentagon:
    kind: shape
    parts: [{extrude: {polygon: {regular: {sides: 5, radius: 0.031}}, height: 0.018}}]
  triangle:
    kind: shape
    parts: [{extrude: {polygon: {regular: {sides: 3, radius: 0.035}}, height: 0.018}}]
  diamond:
    kind: shape
    parts: [{extrude: {polygon: {points: [[0, 0.036], [0.024, 0], [0, -0.036], [-0.024, 0]]}, height: 0.018}}]
  cross:
    kind: shape
    parts: [{extrude: {polygon: {cross: {arm: 0.031, half_width: 0.01}}, height: 0.018}}]
  l_block:
    kind: shape
    shape: L-block
    parts: [{extrude: {polygon: {points: [[0, 0], [0.052, 0], [0.052, 0.018], [0.018, 0.018], [0.018, 0.052], [0, 0.052]]}, height: 0.02}}]
  arch:
    kind: shape
    parts: [{extrude: {polygon: {arch: {width: 0.06, height: 0.036, radius: 0.015}}, height: 0.02}}]
  pan:
    kind: shape
    category: utensil
    facts: [for_cooking]
    parts:
      - lathe: {profile: [[0, 0], [0.036, 0], [0.040, 0.013], [0.037, 0.013], [0.034, 0.003], [0, 0.003]]}
      - box: [0.026, 0.006, 0.003]
        pos: [0.062, 0, 0.010]
  tray:
    kind: shape
    category: container
    facts: [holds_food]
    parts:
      - box: [0.032, 0.024, 0.002]
        pos: [0, 0, 0.002]
      - box: [0.032, 0.002, 0.013]
        pos: [0, 0.022, 0.013]
      - box: [0.032, 0.002, 0.013]
        pos: [0, -0.022, 0.013]
      - box: [0.002, 0.02, 0.013]
        pos: [0.03, 0, 0.013]
      - box: [0.002, 0.02, 0.013]
        pos: [-0.03, 0, 0.013]
  letter_A:
    kind: shape
    shape: letter A
    parts:
      - extrude: {polygon: {points: [[0, 0], [0.012, 0], [0.0155, 0.011], [0.023, 0.011], [0.023, 0.021], [0.0185, 0.021], [0.023, 0.036], [0.023, 0.05], [0.017, 0.05]]}, height: 0.015}
      - extrude: {polygon: {points: [[0.046, 0], [0.034, 0], [0.0305, 0.011], [0.023, 0.011], [0.023, 0.021], [0.0275, 0.021], [0.023, 0.036], [0.023, 0.05], [0.029, 0.05]]}, height: 0.015}
  letter_E:
    kind: shape
    shape: letter E
    parts:
      - extrude: {polygon: {points: [[0, 0], [0.038, 0], [0.038, 0.012], [0.012, 0.012], [0.012, 0.019], [0.032, 0.019], [0.032, 0.031], [0.012, 0.031], [0.012, 0.038], [0.038, 0.038], [0.038, 0.05], [0, 0.05]]}, height: 0.015}
  letter_T:
    kind: shape
    shape: letter T
    parts:
      - extrude: {polygon: {points: [[0.019, 0], [0.031, 0], [0.031, 0.038], [0.05, 0.038], [0.05, 0.05], [0, 0.05], [0, 0.038], [0.019, 0.038]]}, height: 0.015}
  letter_V:
    kind: shape
    shape: letter V
    parts:
      - extrude: {polygon: {points: [[0.016, 0], [0.030, 0], [0.046, 0.05], [0.034, 0.05], [0.023, 0.016], [0.012, 0.05], [0, 0.05]]}, height: 0.015}
  letter_M:
    kind: shape
    shape: letter M
    parts:
      - extrude: {polygon: {points: [[0, 0], [0.011, 0], [0.011, 0.03], [0.0225, 0.013], [0.034, 0.03], [0.034, 0], [0.045, 0], [0.045, 0.05], [0.034, 0.05], [0.0225, 0.032], [0.011, 0.05], [0, 0.05]]}, height: 0.015}

  # Everyday objects.
  apple:
    kind: object
    category: fruit
    facts: [edible, grows_on_trees]
    colors: [red, green, yellow]
    textures: [plain]
    parts:
      - lathe: {profile: [[0, 0], [0.012, 0], [0.024, 0.008], [0.029, 0.025], [0.026, 0.042], [0.012, 0.05], [0.004, 0.046], [0, 0.046]], smooth: true}
      - cylinder: {radius: 0.0022, half_height: 0.007}
        pos: [0, 0, 0.052]
        color: brown
  orange:
    kind: object
    category: fruit
    facts: [edible, peelable, juicy]
    colors: [orange]
    textures: [plain]
    parts:
      - lathe: {profile: [[0, 0], [0.01, 0], [0.023, 0.008], [0.029, 0.026], [0.023, 0.045], [0.01, 0.052], [0, 0.053]], smooth: true}
      - cylinder: {radius: 0.003, half_height: 0.0015}
        pos: [0, 0, 0.053]
        color: green
  banana:
    kind: object
    category: fruit
    facts: [edible, peelable]
    colors: [yellow, green]
    textures: [plain]
    parts:
      - tube:
          path: [[-0.050, 0.0, 0.004], [-0.036, -0.017, 0.008], [-0.018, -0.027, 0.011], [0.0, -0.030, 0.012], [0.018, -0.027, 0.011], [0.036, -0.017, 0.008], [0.050, 0.0, 0.004]]
          radius: [0.004, 0.008, 0.011, 0.012, 0.011, 0.008, 0.004]
  cup:
    kind: object
    category: container
    facts: [holds_liquid, for_drinking]
    colors: [white, red, blue, green, yellow]
    textures: [plain, stripes, polka_dot]
    parts:
      - lathe: {profile: [[0, 0], [0.021, 0], [0.025, 0.05], [0.022, 0.05], [0.018, 0.004], [0, 0.004]]}
      - tube: {path: [[0.022, 0, 0.040], [0.034, 0, 0.037], [0.038, 0, 0.026], [0.034, 0, 0.014], [0.021, 0, 0.011]], radius: 0.004}
  bottle:
    kind: object
    category: container
    facts: [holds_liquid, for_drinking]
    colors: [green, blue, brown, red]
    textures: [plain, stripes]
    parts:
      - lathe: {profile: [[0, 0], [0.021, 0], [0.021, 0.058], [0.010, 0.074], [0.009, 0.088], [0, 0.088]]}
      - cylinder: {radius: 0.0105, half_height: 0.006}
        pos: [0, 0, 0.092]
        color: white
  plate:
    kind: object
    category: container
    facts: [holds_food]
    colors: [white, blue, red, yellow]
    textures: [plain, checker, polka_dot]
    parts:
      - lathe: {profile: [[0, 0], [0.033, 0], [0.045, 0.008], [0.042, 0.008], [0.031, 0.003], [0, 0.003]]}
  hammer:
    kind: object
    category: tool
    facts: [drives_nails]
    colors: [brown, red, black, yellow]
    textures: [plain, wood]
    parts:
      - box: [0.05, 0.007, 0.006]
        pos: [-0.008, 0, 0.006]
      - box: [0.009, 0.024, 0.01]
        pos: [0.05, 0, 0.01]
        color: gray
  screwdriver:
    kind: object
    category: tool
    facts: [fixes_screws]
    colors: [red, yellow, blue, green, black]
    textures: [plain, stripes]
    parts:
      - extrude: {polygon: {regular: {sides: 6, radius: 0.009, rotation: 30}}, height: 0.048}
        euler: [0, 90, 0]
        pos: [-0.05, 0, 0.0078]
      - cylinder: {radius: 0.0025, half_height: 0.032}
        euler: [0, 90, 0]
        pos: [0.03, 0, 0.0078]
        color: gray
  knife:
    kind: object
    category: utensil
    facts: [can_cut]
    colors: [black, brown, red, white]
    textures: [plain, wood]
    parts:
      - box: [0.026, 0.0075, 0.005]
        pos: [-0.026, 0, 0.005]
      - extrude: {polygon: {points: [[0, -0.009], [0.058, -0.009], [0.075, 0.003], [0.0, 0.009]]}, height: 0.003}
        pos: [0, 0, 0.0035]
        color: gray
  spoon:
    kind: object
    category: utensil
    facts: [for_stirring, for_eating]
    colors: [gray, white, black]
    textures: [plain]
    parts:
      - lathe: {profile: [[0, 0], [0.01, 0.001], [0.016, 0.008], [0.014, 0.008], [0.009, 0.003], [0, 0.002]]}
        pos: [0.04, 0, 0]
      - box: [0.034, 0.0042, 0.0016]
        pos: [-0.008, 0, 0.0016]
  book:
    kind: object
    category: stationery
    facts: [for_reading]
    colors: [red, blue, green, purple, black, orange]
    textures: [plain, stripes, checker]
    parts:
      - box: [0.04, 0.03, 0.0015]
        pos: [0, 0, 0.0015]
      - box: [0.04, 0.03, 0.0015]
        pos: [0, 0, 0.0215]
      - box: [0.0015, 0.03, 0.0085]
        pos: [-0.0385, 0, 0.0115]
      - box: [0.0383, 0.029, 0.0085]
        pos: [0.0005, 0, 0.0115]
        color: white
  pencil:
    kind: object
    category: stationery
    facts: [for_writing]
    colors: [yellow, red, blue, green]
    textures: [plain]
    parts:
      - extrude: {polygon: {regular: {sides: 6, radius: 0.0045, rotation: 30}}, height: 0.075}
        euler: [0, 90, 0]
        pos: [-0.04, 0, 0.0045]
      - lathe: {profile: [[0, 0], [0.0045, 0], [0, 0.014]]}
        euler: [0, 90, 0]
        pos: [0.035, 0, 0.0045]
        color: brown

tasks:
  - id: screwdriver_screw
    tool: screwdriver
    target: screw
    action: screwing
    feature: tip
    feature_key: tip
    feature_type: vertex
    examples:
      - tighten the screw
      - screw this into the wall
      - drive the screw into the board
      - loosen that screw
      - undo the screws on the panel
    image_prompt: >-
      Show only a screwdriver and a screw. The screwdriver's tip seated in the slot of the screw
      head, the shaft in line with the screw. The tip should be clearly visible. Use a plain white
      background.
    detection_query: Where is 'the end of the screwdriver that sits in the screw head' in the image?
  - id: knife_cut
    tool: knife
    target: bread
    action: cutting
    feature: cutting edge
    feature_key: cutting_edge
    feature_type: edge
    examples:
      - cut the bread
      - slice the loaf
      - cut me a slice of bread
      - chop the cheese
      - carve the roast
    image_prompt: >-
      Show only a knife and a loaf of bread. The knife's blade resting on top of the loaf just
      before it cuts, the sharp edge touching the crust. The whole blade should be clearly visible
      from the side. Use a plain white background.
    detection_query: Where is 'the part of the knife that touches the bread' in the image?
  - id: spatula_flip
    tool: spatula
    target: pancake
    action: flipping
    feature: blade
    feature_key: blade
    feature_type: plane
    examples:
      - flip the pancake
      - turn the burger over
      - lift the omelette out of the pan
      - scoop up the fried egg
    image_prompt: >-
      Show only a spatula and a pancake. The spatula's flat blade slid under the pancake, about to
      lift it. The blade should be clearly visible. Use a plain white background.
    detection_query: Where is 'the part of the spatula that is under the pancake' in the image?
  - id: salt_dispense
    tool: salt_shaker
    target: plate
    action: dispensing
    feature: dispensing top
    feature_key: dispensing_top
    feature_type: plane
    examples:
      - salt my food
      - sprinkle some salt on the plate
      - season the dish with salt
      - add pepper to the soup
    image_prompt: >-
      Show only a salt shaker and a plate. The salt shaker held upside down above the plate, salt
      falling from the holes of its top. The top with its holes should be clearly visible. Use a
      plain white background.
    detection_query: Where is 'the part of the salt shaker that the salt falls out of onto the plate' in the image?
  - id: drill_hole
    tool: power_drill
    target: wood_board
    action: drilling
    feature: chuck tip
    feature_key: chuck_tip
    feature_type: vertex
    examples:
      - drill a hole in the board
      - make a hole in this wall for a dowel
      - bore a hole through the plank
      - drill into the wood
    image_prompt: >-
      Show only a power drill and a wooden board. The drill held square to the board, its chuck
      almost touching the board's surface just before drilling. The front of the chuck should be
      clearly visible. Use a plain white background.
    detection_query: Where is 'the part of the drill closest to the board' in the image?
synonyms:
  screwdriver: [screwdriver]
  screw: [screw, screws, bolt, fastener]
  screwing: [tighten, screw, loosen, undo, unscrew, fasten, turn the screw]
  knife: [knife, blade]
  bread: [bread, loaf, cheese, roast, tomato, cake, baguette, apple, onion, carrot, potato, cucumber, melon, steak,
         ham, sausage, vegetable, fruit]   # what a knife cuts in a kitchen
  cutting: [cut, slice, chop, carve, dice, trim]
  spatula: [spatula, turner, fish slice]
  pancake: [pancake, burger, omelette, egg, fried egg, patty, crepe]
  flipping: [flip, turn over, lift, scoop, scoop up, toss]
  salt_shaker: [salt shaker, shaker, pepper shaker, pepper pot, salt cellar]   # salt itself is what it holds
  plate: [plate, dish, saucer, platter]
  meal: [food, soup, meal, salad, fries, dinner, lunch, breakfast]   # what lies on a plate, not the plate itself
  dispensing: [sprinkle, season, dispense, shake, salt, add salt, add pepper]
  power_drill: [drill, power drill, cordless drill]
  wood_board: [board, plank, wood, wall, timber]
  drilling: [drill, bore, make a hole, hole, drill a hole]

# Household tasks: vessels set down or filled, a pitcher pouring, spoons and ladles scooping, food in
# a frying pan or on a plate. Frames follow docs/design.md: an opening is its rim's plane (origin at the
# rim circle's centre, z out of the opening), a bottom is the footprint on the support (z out of the
# object), a scoop is the plane of the spoon's bowl rim (z out of the concave side), a cooking or
# serving surface is the inner surface (z up), a pitcher's spout is a vertex at its lip (z the pouring
# direction).
tasks:
  - id: bowl_place
    tool: bowl
    target: table
    action: placing
    feature: outer bottom
    feature_key: bottom
    feature_type: plane
    examples:
      - put the bowl on the table
      - stand the bowl on the worktop
      - put down the soup bowl
      - leave the bowl on the desk
    image_prompt: >-
      Show only a bowl and a table top. The bowl standing upright on the table, its outer bottom
      resting flat on the table surface. The bowl seen slightly from below the table edge so that its
      foot is clearly visible. Use a plain white background.
    detection_query: Where is 'the bowl surface which touches the table' in the image?
  - id: bowl_fill
    tool: bowl
    target: bottle
    action: filling
    feature: opening
    feature_key: opening
    feature_type: plane
    examples:
      - fill the bowl with water
      - pour the milk into the cereal bowl
      - top up the bowl
    image_prompt: >-
      Show only a bowl and a bottle. The bottle tilted above the bowl, pouring water into the bowl's
      opening. The round opening should be clearly visible from above. Use a plain white background.
    detection_query: Where is 'the part of the bowl that the water from the bottle flows into' in the image?
  - id: cup_place
    tool: cup
    target: table
    action: placing
    feature: outer bottom
    feature_key: bottom
    feature_type: plane
    examples:
      - put the cup on the table
      - set the paper cup down on the desk
      - stand the beaker on the bench
    image_prompt: >-
      Show only a cup without a handle and a table top. The cup standing upright on the table, its
      outer bottom resting flat on the table. The bottom rim should be clearly visible. Use a plain
      white background.
    detection_query: Where is 'the cup surface which touches the table' in the image?
  - id: cup_fill
    tool: cup
    target: bottle
    action: filling
    feature: opening
    feature_key: opening
    feature_type: plane
    examples:
      - fill the cup with water
      - pour some juice into my cup
      - top up the beaker from the bottle
    image_prompt: >-
      Show only a cup without a handle and a bottle. The bottle tilted above the cup, pouring water
      into the cup's opening. The round opening should be clearly visible from above. Use a plain
      white background.
    detection_query: Where is 'the part of the cup that the water from the bottle flows into' in the image?
  - id: glass_place
    tool: glass
    target: table
    action: placing
    feature: outer bottom
    feature_key: bottom
    feature_type: plane
    examples:
      - put the glass on the table
      - set the wine glass down on the counter
      - stand the drinking glass on the shelf
    image_prompt: >-
      Show only a drinking glass and a table top. The glass standing upright on the table, its base
      resting flat on the table. The base should be clearly visible. Use a plain white background.
    detection_query: Where is 'the glass surface which touches the table' in the image?
  - id: glass_fill
    tool: glass
    target: bottle
    action: filling
    feature: opening
    feature_key: opening
    feature_type: plane
    examples:
      - fill the glass with water
      - pour me a glass of milk
      - top up the glass from the bottle
    image_prompt: >-
      Show only a drinking glass and a bottle. The bottle tilted above the glass, pouring water into
      its opening. The round opening should be clearly visible from above. Use a plain white background.
    detection_query: Where is 'the part of the glass that the water from the bottle flows into' in the image?
  - id: pitcher_pour
    tool: pitcher
    target: mug
    action: pouring
    feature: spout
    feature_key: spout
    feature_type: vertex
    examples:
      - pour water from the pitcher into the mug
      - pour the lemonade out of the jug
      - serve the water from the carafe
    image_prompt: >-
      Show only a pitcher and a mug. The pitcher tipped forward above the mug, water leaving its spout
      and falling into the mug. The spout should be clearly visible from the side. Use a plain white
      background.
    detection_query: Where is 'the part of the pitcher that the water leaves through' in the image?
  - id: spoon_scoop
    tool: spoon
    target: bowl
    action: scooping
    feature: scoop
    feature_key: scoop
    feature_type: plane
    examples:
      - scoop the sugar out of the bowl with a spoon
      - use a spoon to get some jam
      - stir a teaspoon of honey into the tea
      - stir the sauce in the pot
      - eat the yoghurt with a spoon
      - a spoonful of sugar in my coffee
      - measure out a tablespoon of flour
    image_prompt: >-
      Show only a spoon and a bowl. The spoon's bowl dipped into the bowl, its hollow side up, about to
      lift some sugar. The hollow of the spoon should be clearly visible from above. Use a plain white
      background.
    detection_query: Where is 'the part of the spoon that holds the sugar' in the image?
  - id: ladle_serve
    tool: ladle
    target: bowl
    action: ladling
    feature: scoop
    feature_key: scoop
    feature_type: plane
    examples:
      - ladle the soup into the bowls
      - serve the stew with the ladle
      - scoop some broth out of the pot with the ladle
    image_prompt: >-
      Show only a ladle and a pot. The ladle's deep bowl dipped into the pot, hollow side up, the long
      handle rising over the rim. The hollow of the ladle should be clearly visible from above. Use a
      plain white background.
    detection_query: Where is 'the part of the ladle that holds the soup' in the image?
  - id: pan_fry
    tool: frying_pan
    target: egg
    action: frying
    feature: cooking surface
    feature_key: cooking_surface
    feature_type: plane
    examples:
      - fry an egg in the pan
      - cook the omelette in the frying pan
      - sear the steak in the skillet
    image_prompt: >-
      Show only a frying pan and a fried egg. The egg lying flat on the floor of the pan, the pan seen
      from above at an angle. The flat cooking surface should be clearly visible around the egg. Use a
      plain white background.
    detection_query: Where is 'the part of the pan that the egg lies on' in the image?
  - id: plate_serve
    tool: plate
    target: egg
    action: serving
    feature: serving surface
    feature_key: serving_surface
    feature_type: plane
    examples:
      - put the food on the plate
      - serve the eggs on a plate
      - lay the toast on the dinner plate
    image_prompt: >-
      Show only a plate and a fried egg. The egg lying flat in the middle of the plate, the plate seen
      from above at an angle. The flat serving surface should be clearly visible around the egg. Use a
      plain white background.
    detection_query: Where is 'the part of the plate that the egg lies on' in the image?
synonyms:
  bowl: [bowl, salad bowl, soup bowl, cereal bowl, mixing bowl, sugar, jam, honey, broth, stew]
  cup: [cup, beaker, tumbler, paper cup, plastic cup, measuring cup, stacking cup]
  glass: [glass, wine glass, drinking glass, water glass, tumbler glass]
  pitcher: [pitcher, jug, carafe, water jug]
  spoon: [spoon, teaspoon, tablespoon, spoonful, serving spoon, wooden spoon]
  ladle: [ladle]
  frying_pan: [frying pan, pan, skillet, frypan, wok]
  plate: [plate, dinner plate, side plate, platter]
  # not "sandwich": a request about making one ("make me a sandwich") names no task, and as the knowledge
  # base grows the food word alone came to match the spatula's task
  egg: [egg, eggs, fried egg, omelette, pancake, steak, bacon, toast, sausage, cake, salad]
  scooping: [scoop, spoon, stir, get some, take some, dish out]
  ladling: [ladle, serve, scoop, dish out]
  frying: [fry, cook, sear, saute, heat]
  serving: [serve, dish up, plate up, lay, put]

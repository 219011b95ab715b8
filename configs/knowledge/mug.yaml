tasks:
  - id: mug_place
    tool: mug
    target: table
    action: placing
    feature: outer bottom
    feature_key: bottom
    feature_type: plane
    examples:
      - put the mug on the table
      - set the mug down on the desk
      - place the mug on the counter
      - put down the coffee cup
      - stand the mug on the shelf
    image_prompt: >-
      Show only a mug and a table top. The mug standing upright on the table, its outer bottom
      resting flat on the table surface with no gap. The mug seen slightly from below the table edge
      so that the bottom rim is clearly visible. Use a plain white background.
    detection_query: Where is 'the mug surface which touches the table' in the image?
  - id: mug_fill
    tool: mug
    target: bottle
    action: filling
    feature: opening
    feature_key: opening
    feature_type: plane
    examples:
      - fill the mug with water
      - pour some milk into my mug
      - fill up the coffee cup
      - top up the mug from the bottle
    image_prompt: >-
      Show only a mug and a bottle. The bottle tilted above the mug, pouring water into the mug's
      opening. The mug's round opening should be clearly visible from above. Use a plain white
      background.
    detection_query: Where is 'the part of the mug that the water from the bottle flows into' in the image?
  - id: mug_pour
    tool: mug
    target: bowl
    action: pouring
    feature: opening
    feature_key: opening
    feature_type: plane
    examples:
      - pour the coffee from the mug into the bowl
      - empty the mug into the sink
      - tip the mug out over the bowl
      - pour out the tea
    image_prompt: >-
      Show only a mug and a bowl. The mug tilted over the bowl, pouring its contents out of its
      opening into the bowl. The rim of the mug's opening should be clearly visible. Use a plain
      white background.
    detection_query: Where is 'the part of the mug that the liquid leaves through towards the bowl' in the image?
synonyms:
  mug: [mug, coffee cup, coffee mug, teacup, tea cup]
  table: [table, desk, counter, countertop, shelf, surface, bench, worktop]
  placing: [put, place, set, set down, put down, stand, rest, leave, put on]
  filling: [fill, fill up, top up, refill, pour into, pour in]
  pouring: [pour, pour out, empty, tip, tip out, drain, decant, pour from]
  bottle: [bottle, jug, carafe, pitcher, kettle, water, milk, juice, lemonade, coffee, tea, wine, soda]
  bowl: [bowl, sink, basin, pot]

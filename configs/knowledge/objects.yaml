# Things people handle that no task of this knowledge base has a twin of. A request that names one
# as what it acts with ("put the bowl on the table", "pour from the pitcher") is refused with the
# tools the knowledge base knows, instead of being matched to another tool's task. An entry here is
# ignored once a task uses it as its tool.
objects:
  bowl: [bowl, salad bowl, soup bowl, cereal bowl, mixing bowl]
  pitcher: [pitcher, jug, carafe, jar]
  glass: [glass, wine glass, tumbler glass, drinking glass]
  spoon: [spoon, teaspoon, tablespoon, spoonful]
  ladle: [ladle]
  frying_pan: [frying pan, pan, skillet, wok, saucepan]
  plate: [plate, dish, saucer, platter]
  fork: [fork]
  whisk: [whisk]
  tongs: [tongs]
  kettle: [kettle, teapot]
  wrench: [wrench, spanner]
  pliers: [pliers]
  scissors: [scissors, shears]
  saw: [saw, handsaw]
  chisel: [chisel]
  file: [file, rasp]
  paintbrush: [paintbrush, brush]
  broom: [broom, mop]
  tray: [tray]
  bottle_opener: [bottle opener, corkscrew]
  peeler: [peeler, grater]
  rolling_pin: [rolling pin]

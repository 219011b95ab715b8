# How large real tools of each kind are: the longest extent (the long side of the object's bounding box:
# overall length for a knife, a spoon or a hammer; the larger of height and width with the handle for a mug
# or a jug; diameter with the handle for a pan), shortest and longest over the makes people own.
#
# The isolate stage uses it to tell the tool from other objects in a scene: the twin scaled onto a 20 cm
# knife is a spatula too short to exist, while a small mug the twin fits at 0.7 of its size is still a mug.
# A candidate outside the range is penalised softly, so a range must cover every make (miniature and
# outsize ones included), not the usual one. The numbers are what such household objects measure in the
# world, from the sizes makers and retailers list for their ranges and from the standards named; they are
# not measured on any mesh of this project. A tool without an entry here gets a prior relative to its twin.
tool_sizes:
  hammer:
    length_m: [0.12, 0.95]
    source: >-
      claw hammers are sold 28-36 cm long (16-20 oz heads), stubby and jeweller's hammers from about
      12-15 cm, tack and pin hammers 25-30 cm, club hammers and mallets 25-40 cm, framing hammers up to
      about 45 cm, and long-handled sledgehammers 60-90 cm
  screwdriver:
    length_m: [0.07, 0.50]
    source: >-
      blade lengths in ISO 2380 (slotted) and ISO 8764 (cross-recess) ranges run from about 25 mm
      (stubby) to 300 mm, plus a 45-130 mm handle; precision drivers are about 8-16 cm overall
  knife:
    length_m: [0.15, 0.48]
    source: >-
      overall length: paring knives 17-22 cm (7-10 cm blades), table knives 20-25 cm, utility knives
      about 25 cm, chef's knives 30-38 cm (20-25 cm blades), bread and carving knives up to about 45 cm
  spatula:
    length_m: [0.24, 0.50]
    source: >-
      kitchen turners (pancake, fish and slotted turners) are sold 28-38 cm long, short ones from about
      25 cm; grill spatulas reach about 45-48 cm
  salt_shaker:
    length_m: [0.04, 0.30]
    source: >-
      salt and pepper shakers stand 5-15 cm high; salt mills and grinders up to about 30 cm
  power_drill:
    length_m: [0.13, 0.45]
    source: >-
      compact and sub-compact cordless drills are 14-20 cm long (front to back) and 17-24 cm high;
      hammer drills 22-30 cm; SDS rotary hammers up to about 40 cm
  mug:
    length_m: [0.07, 0.18]
    source: >-
      espresso cups are 6-7 cm high and 8-9 cm wide with the handle; mugs hold 200-500 ml, 8-12 cm high
      and 11-15 cm wide with the handle; large soup and beer mugs up to about 17 cm
  cup:
    length_m: [0.05, 0.22]
    source: >-
      a cup or glass: espresso cups and shot glasses from about 5-6 cm; tea and coffee cups 7-10 cm high;
      measuring cups 9-15 cm with the handle; 1 l measuring jugs up to about 20 cm
  glass:
    length_m: [0.05, 0.28]
    source: >-
      shot glasses are 5-7 cm high, tumblers 8-12 cm, highball and pint glasses 13-18 cm, wine and beer
      glasses up to about 25 cm
  bowl:
    length_m: [0.07, 0.40]
    source: >-
      diameter: dip bowls and ramekins 7-10 cm, cereal and soup bowls 14-19 cm, serving and mixing bowls
      up to about 35 cm
  pitcher:
    length_m: [0.09, 0.32]
    source: >-
      milk jugs and creamers are about 9-12 cm high; 1-2 l pitchers and water jugs 20-30 cm
  spoon:
    length_m: [0.11, 0.42]
    source: >-
      teaspoons are 12-15 cm long, dessert and table spoons 17-21 cm, serving spoons 23-32 cm, wooden
      cooking spoons 25-40 cm
  ladle:
    length_m: [0.17, 0.45]
    source: >-
      sauce ladles from about 18 cm; soup ladles 28-35 cm; large stock-pot ladles up to about 42 cm
  frying_pan:
    length_m: [0.22, 0.62]
    source: >-
      the diameter with the handle: pans of 12-32 cm across with handles of 10-26 cm, from small egg
      pans (about 24 cm in all) to large skillets (about 58 cm)
  plate:
    length_m: [0.12, 0.45]
    source: >-
      saucers and side plates 13-20 cm across, dinner plates 25-30 cm, platters up to about 40 cm
  wrench:
    length_m: [0.08, 0.50]
    source: >-
      combination spanners (ISO 7738, DIN 3113) run from about 10 cm (6-8 mm) to 40 cm (32 mm) and
      more; adjustable wrenches 10-45 cm
  pliers:
    length_m: [0.10, 0.32]
    source: >-
      mini and electronics pliers from about 11 cm; combination, long-nose and side-cutting pliers
      (ISO 5746 and ISO 5745) 14-20 cm; large water-pump pliers up to about 30 cm
  scissors:
    length_m: [0.08, 0.32]
    source: >-
      nail and embroidery scissors from about 9 cm; household and kitchen scissors 17-22 cm; tailor's
      shears up to about 30 cm

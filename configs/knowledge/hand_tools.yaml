# Tasks done with the hand tools that grip or cut: an open-end wrench on a nut, pliers on a wire, scissors on a string.
tasks:
  - id: wrench_tighten
    tool: wrench
    target: nut
    action: tightening
    feature: head face around the jaw opening
    feature_key: head_face
    feature_type: plane
    examples:
      - tighten the nut with a wrench
      - loosen this bolt with the spanner
      - turn the nut with the wrench
      - undo the hex nut
      - fasten the bolt with a spanner
      - put the spanner on the nut
    image_prompt: >-
      Show only an open-end wrench and a hex nut on a bolt. The wrench's open jaws are around the nut, the
      flat face of the wrench head level with the top of the nut and clearly visible, seen from above at an
      angle. Use a plain white background to isolate the wrench, the nut and the wrench head.
    detection_query: Where is 'the wrench head whose jaws hold the nut' in the image?
  - id: pliers_grip
    tool: pliers
    target: wire
    action: gripping
    feature: jaw tips
    feature_key: jaw_tips
    feature_type: vertex
    examples:
      - grip the wire with pliers
      - hold this wire with the pliers
      - pinch the cable with pliers
      - bend the wire with the pliers
      - pull the pin out with pliers
    image_prompt: >-
      Show only a pair of pliers and a wire. The tips of the closed pliers jaws are touching the wire, seen
      from the side, the jaws clearly visible. Use a plain white background to isolate the pliers, the wire
      and the jaw tips.
    detection_query: Where is 'the part of the pliers which touches the wire' in the image?
  - id: scissors_cut
    tool: scissors
    target: wire
    action: snipping
    feature: cutting edge of the lower blade
    feature_key: blade_edge
    feature_type: edge
    examples:
      - cut the string with scissors
      - snip this thread with the scissors
      - trim the ribbon with scissors
      - cut the twine
      - snip the string
      - cut the paper with scissors
    image_prompt: >-
      Show only a pair of open scissors and a piece of string. The string lies in the V between the open blades,
      against the cutting edge of the lower blade, seen from the side and above, the blades clearly visible. Use a
      plain white background to isolate the scissors, the string and the cutting edge.
    detection_query: Where is 'the scissors blade edge that the string rests on' in the image?
# The verbs of turning (tighten, loosen, undo) are the screwdriver's "screwing" concept (tools.yaml): what
# tells the wrench's task apart is the nut or the wrench named.
synonyms:
  wrench: [wrench, spanner, open end wrench]
  pliers: [pliers, pincers, needle nose pliers]
  nut: [nut, hex nut, nuts, wheel nut]
  gripping: [grip, hold, pinch, bend, pull, clamp]
  wire: [wire, cable, pin, wires, string, thread, twine, ribbon, yarn, paper]
  scissors: [scissors, shears, snips]
  snipping: [snip, trim, cut off]

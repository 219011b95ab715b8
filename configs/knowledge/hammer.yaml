# Tasks done with a hammer. Each task: the tool and the other object of the relation, the action,
# the geometric feature that matters, example phrasings (more phrasings = better matching), and the
# two prompts of the feature paper: the text-to-image prompt and the relation-based detection query.
tasks:
  - id: hammer_nail
    tool: hammer
    target: nail
    action: hammering
    feature: striking face
    feature_key: striking_face
    feature_type: plane
    examples:
      - please put a nail in the wall
      - hammer the nail into the wall
      - drive this nail into the board
      - knock a nail into the plank
      - nail this picture hook to the wall
      - tap the nail in
    image_prompt: >-
      Show only hammer and nail. The hammer and nail in position just before the hammer strikes the
      nail. The metal hammer head should be clearly visible, with the flat striking face oriented
      directly towards the camera. The striking face of the hammer head should be barely touching
      the top of the nail head, with no gap between them. Use a plain white background to isolate
      the hammer, nail, and striking face clearly.
    detection_query: Where is 'the hammer surface which touches the nail' in the image?
synonyms:
  hammering: [hammer, hammering, pound, drive, knock, strike, bang, hit, tap, nail in, whack]
  nail: [nail, nails, tack, brad, spike, pin, picture hook]
  wall: [wall, board, plank, wood, beam, timber, fence]

flow: feature
task: "please put a nail in the wall"

"""The arm's maths: the arm model as data, servo maps, kinematics, joint plans and their safety checks."""

"""A person in the loop: ``acord-bench play`` (one live session in the PyBullet GUI), input
sources (GUI sliders, keys, a gamepad, or a script standing in for the person), recordings,
``acord-bench study`` (a counterbalanced study) and its report."""

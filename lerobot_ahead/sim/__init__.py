"""MuJoCo simulation components: robot models, dynamic scenes and privileged ground truth."""
